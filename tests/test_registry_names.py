"""A controller's, an optimiser's or an export format's name is written where it is
declared (its registry) and read from there everywhere else: a string literal of a
registered name outside those places fails here, so a renamed or added entry cannot
leave a copy behind. Docstrings are prose and do not count. The same for the lane count,
`sim.lanes.LANES`: declared once, and a module that works with lanes reads it from there."""

from __future__ import annotations

import ast
from pathlib import Path

from gaintune.sim.controllers import CONTROLLERS
from gaintune.sim.lanes import LANES
from gaintune.tuner.best_gains import EXPORT_FORMATS
from gaintune.tuner.optimizers import OPTIMIZERS
from tests.conftest import ROOT

PACKAGE = ROOT / "gaintune"
NAMES = {*CONTROLLERS, *OPTIMIZERS, *EXPORT_FORMATS}
# the declarations: the registries themselves and the named sets and defaults built on them
DECLARED = {
    "sim/controllers",  # each controller's module names itself; __init__ registers it
    "tuner/optimizers",  # the optimiser registry and its engines
    "tuner/best_gains.py",  # EXPORT_FORMATS
    "ident/__init__.py",  # ROBOT_CONTROLLER: what a robot's log ran under by default
    "ident/searches.py",  # METHODS: the fit's own least_squares and cmaes (not the optimiser)
}
# data keyed by name, not code: the paper's published figures per controller, and the
# request body the OpenAPI page shows as its example
DATA = {"report/disturbance.py", "report/mismatch.py", "api/schemas.py"}


def literals_of_names(path: Path) -> list[tuple[int, str]]:
    tree = ast.parse(path.read_text())
    docstrings = {
        id(node.body[0].value)
        for node in ast.walk(tree)
        if isinstance(node, ast.Module | ast.ClassDef | ast.FunctionDef | ast.AsyncFunctionDef)
        and node.body
        and isinstance(node.body[0], ast.Expr)
        and isinstance(node.body[0].value, ast.Constant)
    }
    return [
        (node.lineno, node.value)
        for node in ast.walk(tree)
        if isinstance(node, ast.Constant)
        and isinstance(node.value, str)
        and node.value in NAMES
        and id(node) not in docstrings
    ]


def allowed(relative: str) -> bool:
    return relative in DATA or any(
        relative == place or relative.startswith(place + "/") for place in DECLARED
    )


def test_registered_names_are_written_only_where_they_are_declared() -> None:
    found = [
        f"gaintune/{relative}:{line}: {name!r}"
        for path in sorted(PACKAGE.rglob("*.py"))
        if not allowed(relative := path.relative_to(PACKAGE).as_posix())
        for line, name in literals_of_names(path)
    ]
    assert not found, "read these from their registry:\n" + "\n".join(found)


def test_the_check_finds_a_planted_literal(tmp_path: Path) -> None:
    planted = tmp_path / "planted.py"
    planted.write_text('"""Mentions pid in prose."""\n\nDEFAULT = "dosmc"\n')
    assert literals_of_names(planted) == [(3, "dosmc")]


def lane_count_literals(path: Path) -> list[int]:
    """Lines of `path` that declare a LANES of their own, or, in a module that works with
    lanes (imports `gaintune.sim.lanes`), write the lane count as a number. An
    `lru_cache(maxsize=16)` is a cache's size, not a lane count."""
    tree = ast.parse(path.read_text())
    declares = [
        node.lineno
        for node in ast.walk(tree)
        if isinstance(node, ast.Assign | ast.AnnAssign)
        and any(
            isinstance(target, ast.Name) and target.id == "LANES"
            for target in (node.targets if isinstance(node, ast.Assign) else [node.target])
        )
    ]
    uses_lanes = any(
        isinstance(node, ast.ImportFrom) and node.module == "gaintune.sim.lanes"
        for node in ast.walk(tree)
    )
    cache_sizes = {
        id(node.value)
        for node in ast.walk(tree)
        if isinstance(node, ast.keyword) and node.arg == "maxsize"
    }
    numbers = [
        node.lineno
        for node in ast.walk(tree)
        if uses_lanes
        and isinstance(node, ast.Constant)
        and type(node.value) is int
        and node.value == LANES
        and id(node) not in cache_sizes
    ]
    return sorted({*declares, *numbers})


def test_the_lane_count_is_read_from_its_declaration() -> None:
    found = [
        f"gaintune/{path.relative_to(PACKAGE).as_posix()}:{line}"
        for path in sorted(PACKAGE.rglob("*.py"))
        if path.relative_to(PACKAGE).as_posix() != "sim/lanes.py"
        for line in lane_count_literals(path)
    ]
    assert not found, "read the lane count from gaintune.sim.lanes.LANES:\n" + "\n".join(found)


def test_the_check_finds_a_planted_lane_count(tmp_path: Path) -> None:
    planted = tmp_path / "planted.py"
    planted.write_text(
        "from functools import lru_cache\n"
        "from gaintune.sim.lanes import Layout\n"
        f"@lru_cache(maxsize={LANES})\n"
        f"def f(b): return b % {LANES}\n"  # 4: the lane count as a number
        f"LANES = {LANES}\n"  # 5: a copy of the declaration
    )
    assert lane_count_literals(planted) == [4, 5]
