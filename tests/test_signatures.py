"""Outside the compiled kernels, no function or record of the package takes more than
five positional arguments, and no call passes more (issue 27, item 2): past five, what
each value means is a position the reader has to count, so the rest go by name
(keyword-only after `*`, or `KW_ONLY` / `kw_only=True` on a dataclass).

Walks the package's syntax trees. The exemptions are listed below, each with why."""

from __future__ import annotations

import ast
from collections.abc import Iterator
from pathlib import Path

from tests.conftest import ROOT

PACKAGE = ROOT / "gaintune"
MOST = 5

# Compiled by numba: positional by necessity (numba's nopython calls and its tuple
# records); the decorators that compile a function where it is defined
COMPILING_DECORATORS = {"jit_inline", "njit", "nb.njit"}
# kernel templates compiled where they are bound (`sim.numba_inline.bind`), not where
# they are defined, and their bodies: the control stage's chunk loops, the joint
# kernel, the arm's per-step loops, and the link's exact step, which the joint kernel
# inlines (`compiled_link_step`) and the arm loop calls on numpy arrays with the same
# arguments
KERNEL_FUNCTIONS = {
    "sim/control_stage.py": {"_start_chunk", "_control_lanes", "_control_chunk"},
    "sim/kernel.py": {"_joint_kernel"},
    "sim/arm.py": {"_arm_start", "_arm_control"},
    "sim/physics.py": {"link_step", "_band_phase"},
}
# the NamedTuples the kernels take as parameters (numba passes them as tuples); their
# fields are the kernels' layout, declared once; constructed by name outside the kernels
KERNEL_RECORDS = {
    "sim/control_stage.py": {"Blocks", "Signals", "Drives", "StepScalars"},
    "sim/metrics.py": {"Holds"},
    "sim/kernel.py": {"JointBody"},
}
# calls into a compiled function (from another compiled function, or the arm loop's
# `link_step`): the callee's positions are the kernel's
KERNEL_CALLEES = {
    "link_step",
    "compiled_link_step",
    "_band_phase",
    "start_chunk",
    "sense_chunk",
    "control_chunk",
    "_edge_metrics",
    "run_over_chunks",  # kernel(*blocks, *inputs): its inputs are the kernel's parameters
}
# other libraries' signatures, not ours: alembic's table, logging's %-arguments,
# pinocchio's algorithms, dask's submit (the function and its arguments), rich's table
# row and progress columns
THIRD_PARTY_CALLS = {
    "op.create_table",
    "log.warning",
    "pin.abaInParallel",
    "client.submit",
    "table.add_row",
    "Progress",
}
# sites that still take more than five positional arguments, to come out of here once
# they take the rest by name (none today)
PENDING: dict[str, set[str]] = {}


def decorator_names(node: ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef) -> set[str]:
    return {ast.unparse(d.func if isinstance(d, ast.Call) else d) for d in node.decorator_list}


def positional_parameters(node: ast.FunctionDef | ast.AsyncFunctionDef) -> int:
    names = [a.arg for a in node.args.posonlyargs + node.args.args]
    return len([n for n in names if n not in ("self", "cls")])


def record_positional_fields(node: ast.ClassDef) -> int | None:
    """How many fields a dataclass or NamedTuple takes by position; None if not a record."""
    decorators = node.decorator_list
    is_dataclass = any("dataclass" in ast.unparse(d) for d in decorators)
    is_named_tuple = any(ast.unparse(b) == "NamedTuple" for b in node.bases)
    if not (is_dataclass or is_named_tuple):
        return None
    if any("kw_only=True" in ast.unparse(d) for d in decorators):
        return 0
    fields = [s for s in node.body if isinstance(s, ast.AnnAssign)]
    for i, statement in enumerate(fields):
        if ast.unparse(statement.annotation).endswith("KW_ONLY"):
            return i
    return len([s for s in fields if not ast.unparse(s.annotation).startswith("ClassVar")])


def violations(path: Path, relative: str) -> Iterator[str]:
    """`relative:line: what` for each definition and call past five positional arguments
    in the module at `path`, the exemptions aside."""
    tree = ast.parse(path.read_text())
    exempt = KERNEL_FUNCTIONS.get(relative, set()) | PENDING.get(relative, set())
    records = KERNEL_RECORDS.get(relative, set())
    kernel_bodies: list[ast.AST] = []
    for node in ast.walk(tree):
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
            if node.name in exempt or decorator_names(node) & COMPILING_DECORATORS:
                kernel_bodies.append(node)
            elif (n := positional_parameters(node)) > MOST:
                yield f"{relative}:{node.lineno}: def {node.name} takes {n} positional"
        elif isinstance(node, ast.ClassDef) and node.name not in exempt | records:
            n = record_positional_fields(node) or 0
            if n > MOST:
                yield f"{relative}:{node.lineno}: record {node.name} takes {n} positional"
    inside_kernels = {id(n) for body in kernel_bodies for n in ast.walk(body)}
    for node in ast.walk(tree):
        if not isinstance(node, ast.Call) or id(node) in inside_kernels:
            continue
        callee = ast.unparse(node.func)
        name = callee.rsplit(".", 1)[-1]
        if callee in THIRD_PARTY_CALLS or name in KERNEL_CALLEES or name in exempt:
            continue
        if len(node.args) > MOST:
            yield f"{relative}:{node.lineno}: {callee}(...) passes {len(node.args)} positional"


def package_violations(package: Path) -> list[str]:
    return [
        found
        for path in sorted(package.rglob("*.py"))
        for found in violations(path, path.relative_to(package).as_posix())
    ]


def test_no_function_record_or_call_takes_more_than_five_positional() -> None:
    found = package_violations(PACKAGE)
    assert not found, "pass these by name (keyword-only after `*`):\n" + "\n".join(found)


def test_the_check_finds_planted_violations(tmp_path: Path) -> None:
    package = tmp_path / "gaintune"
    (package / "sim").mkdir(parents=True)
    (package / "sim" / "kernel.py").write_text(
        "from dataclasses import KW_ONLY, dataclass\n"
        "def f(a, b, c, d, e, g): ...\n"  # 2: six positional
        "def fine(a, b, c, d, e, *, g): ...\n"
        "@jit_inline\n"
        "def compiled(a, b, c, d, e, g): f(1, 2, 3, 4, 5, 6)\n"  # exempt, and its call
        "def _joint_kernel(a, b, c, d, e, g): ...\n"  # a kernel template: exempt
        "@dataclass(frozen=True)\n"
        "class R:\n"  # 8: six positional fields
        "    a: int\n    b: int\n    c: int\n    d: int\n    e: int\n    g: int\n"
        "@dataclass(frozen=True)\n"
        "class K:\n"
        "    a: int\n    _: KW_ONLY\n    b: int\n    c: int\n    d: int\n    e: int\n    g: int\n"
        "fine(1, 2, 3, 4, 5, g=6)\n"
        "f(1, 2, 3, 4, 5, 6)\n"  # 25: six positional
        "log.warning('%s %s %s %s %s', 1, 2, 3, 4, 5)\n"  # logging's: exempt
    )
    assert package_violations(package) == [
        "sim/kernel.py:2: def f takes 6 positional",
        "sim/kernel.py:8: record R takes 6 positional",
        "sim/kernel.py:25: f(...) passes 6 positional",
    ]
