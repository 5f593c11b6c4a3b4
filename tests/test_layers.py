"""The contracts of pyproject.toml ([tool.importlinter], run by `make lint`): the layers
command line -> api -> report -> tuner | ident -> sim, nothing upward, and no cycle among
the modules of each layer. Checked on a copy of the package, as it stands, with one upward
import planted in the simulator, and with one cycle planted in the tuner."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from tests.conftest import ROOT


def lint_imports(package_parent: Path) -> subprocess.CompletedProcess[str]:
    """`lint-imports` with the project's contract on the `gaintune` under `package_parent`."""
    command = Path(sys.executable).parent / "lint-imports"
    return subprocess.run(
        [str(command), "--config", str(ROOT / "pyproject.toml"), "--no-cache"],
        cwd=package_parent,
        env={**os.environ, "PYTHONPATH": str(package_parent)},
        capture_output=True,
        text=True,
        timeout=120,
    )


@pytest.fixture
def copy_of_the_package(tmp_path: Path) -> Path:
    shutil.copytree(
        ROOT / "gaintune", tmp_path / "gaintune", ignore=shutil.ignore_patterns("studies", "*.pyc")
    )
    return tmp_path


def test_the_package_keeps_its_layers(copy_of_the_package: Path) -> None:
    checked = lint_imports(copy_of_the_package)
    assert checked.returncode == 0, checked.stdout + checked.stderr
    assert "2 kept, 0 broken" in checked.stdout


def test_an_upward_import_breaks_the_contract(copy_of_the_package: Path) -> None:
    planted = copy_of_the_package / "gaintune" / "sim" / "errors.py"
    planted.write_text(planted.read_text() + "\nimport gaintune.api.store  # upward\n")
    checked = lint_imports(copy_of_the_package)
    assert checked.returncode == 1, checked.stdout + checked.stderr
    assert "BROKEN" in checked.stdout
    assert "gaintune.sim.errors -> gaintune.api.store" in checked.stdout


def test_an_import_cycle_breaks_the_contract(copy_of_the_package: Path) -> None:
    """The record a run's stages read (`tuner.spec`) importing the run itself: the cycle
    that TYPE_CHECKING imports used to hide."""
    planted = copy_of_the_package / "gaintune" / "tuner" / "spec.py"
    planted.write_text(planted.read_text() + "\nimport gaintune.tuner.tuning  # a cycle\n")
    checked = lint_imports(copy_of_the_package)
    assert checked.returncode == 1, checked.stdout + checked.stderr
    assert "no import cycles" in checked.stdout and "1 kept, 1 broken" in checked.stdout
