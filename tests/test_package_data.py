"""The package finds its data through importlib.resources, never next to a module's
`__file__`, and nothing edits `sys.path` (issue 26 item 1): what the wheel installs is
found where the wheel put it."""

from __future__ import annotations

import ast
import os
import subprocess
from importlib.resources import files
from pathlib import Path

import pytest

from tests.conftest import ROOT

PACKAGE = ROOT / "gaintune"
# `__file__` where it names code, not data: the simulator's sources hashed into the kernel
# cache's key (sim.cache), and the folder this server's `gaintune` was imported from, put on
# its workers' PYTHONPATH (service_commands.worker_command)
CODE_NOT_DATA = {"sim/cache.py", "service_commands.py"}


def modules(folder: Path) -> list[Path]:
    return sorted(p for p in folder.rglob("*.py") if "__pycache__" not in p.parts)


def uses(path: Path, name: str) -> list[int]:
    """The lines of `path` that read `name` (a name, or an attribute such as `x.__file__`)."""
    tree = ast.parse(path.read_text(), str(path))
    return sorted(
        node.lineno
        for node in ast.walk(tree)
        if (isinstance(node, ast.Name) and node.id == name)
        or (isinstance(node, ast.Attribute) and node.attr == name)
    )


def test_no_data_is_found_next_to_a_modules_file() -> None:
    found = {
        str(p.relative_to(PACKAGE)): lines
        for p in modules(PACKAGE)
        if (lines := uses(p, "__file__"))
    }
    assert set(found) <= CODE_NOT_DATA, found


def test_nothing_edits_the_import_path() -> None:
    edits = []
    for folder in ("gaintune", "benchmarks", "tests"):
        for path in modules(ROOT / folder):
            tree = ast.parse(path.read_text(), str(path))
            edits += [
                f"{path.relative_to(ROOT)}:{node.lineno}"
                for node in ast.walk(tree)
                if isinstance(node, ast.Attribute)
                and node.attr == "path"
                and isinstance(node.value, ast.Name)
                and node.value.id == "sys"
            ]
    assert not edits, edits


def test_the_data_lies_in_the_package_resources() -> None:
    """Each data folder or file the package reads is where importlib.resources puts it."""
    from gaintune.api import dashboard, db
    from gaintune.tuner.optimizers import pso  # noqa: F401 (sets LOG_CFG at its import)
    from gaintune.tuner.study import SHIPPED_STUDIES

    package = Path(str(files("gaintune")))
    assert (dashboard.STATIC / "job.js").is_file()
    assert dashboard.PAGES.joinpath("layout.html").is_file()
    assert (db.MIGRATIONS / "env.py").is_file()
    assert (SHIPPED_STUDIES / "examples" / "quick.yaml").is_file()
    for folder in (dashboard.STATIC, db.MIGRATIONS, SHIPPED_STUDIES):
        assert folder.resolve().is_relative_to(package.resolve()), folder
    log_config = Path(os.environ["LOG_CFG"])
    assert log_config.is_file() and log_config.resolve().is_relative_to(package.resolve())
    plotly = Path(str(files("plotly")))
    assert dashboard.PLOTLY_JS.is_file() and dashboard.PLOTLY_JS.is_relative_to(plotly)


def test_the_shipped_studies_are_listed_and_copied_out(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """`gaintune studies` lists the package's studies by the names jobs take, and
    `--copy-to` copies them with their scenarios into a new folder (never over one), where
    they load as they do in the package (their scenarios are named by relative paths)."""
    from gaintune.cli import main
    from gaintune.tuner.study import SHIPPED_STUDIES, load_study

    assert main(["studies"]) == 0
    listed = capsys.readouterr().out.split()
    assert {"examples/quick", "paper/nominal"} <= set(listed)
    copy = tmp_path / "mine"
    assert main(["studies", "--copy-to", str(copy)]) == 0
    copied = sorted(p.relative_to(copy) for p in copy.rglob("*.yaml"))
    assert copied == sorted(p.relative_to(SHIPPED_STUDIES) for p in SHIPPED_STUDIES.rglob("*.yaml"))
    quick = load_study(copy / "examples" / "quick.yaml")
    assert quick.name == load_study(SHIPPED_STUDIES / "examples" / "quick.yaml").name
    assert main(["studies", "--copy-to", str(copy)]) == 2  # exists: refused
    assert "exists; give a new folder" in capsys.readouterr().err


def test_no_empty_file_or_log_is_tracked() -> None:
    """The tree holds no stray output (issue 26: an empty report.log was tracked)."""
    listed = subprocess.run(
        ["git", "-C", str(ROOT), "ls-files", "-z"], capture_output=True, text=True, check=False
    )
    if listed.returncode != 0:
        pytest.skip("not a git checkout")
    tracked = [ROOT / name for name in listed.stdout.split("\0") if name]
    strays = [
        str(p.relative_to(ROOT))
        for p in tracked
        if p.suffix == ".log"
        or (
            p.is_file() and not p.is_symlink() and p.stat().st_size == 0 and p.name != "__init__.py"
        )
    ]
    assert not strays, strays
