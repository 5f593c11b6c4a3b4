"""`.ci/image`, the image's smoke test in CI (issue 26 item 2): with a container engine
that runs it builds the image and runs tests/test_image.py against it; without one it
says why and succeeds, so CI never fails for want of an engine. Driven with stand-in
`podman` and `docker` programs that record how they were called."""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

from tests.conftest import ROOT

SCRIPT = ROOT / ".ci" / "image"


def engine(folder: Path, name: str, codes: dict[str, int]) -> None:
    """A stand-in `name`: records its arguments in calls.log, exits with codes[verb]."""
    cases = "\n".join(f"  {verb}) exit {code};;" for verb, code in codes.items())
    program = folder / name
    program.write_text(
        f'#!/bin/sh\necho "{name} $*" >> "{folder}/calls.log"\ncase "$1" in\n{cases}\n'
        "  *) exit 0;;\nesac\n"
    )
    program.chmod(0o755)


def run_script(folder: Path, pytest_code: int = 0) -> subprocess.CompletedProcess[str]:
    """`.ci/image` with the stand-ins first on the PATH, and a stand-in pytest (recording
    the image it was given) that exits with `pytest_code`."""
    pytest_stand_in = folder / "pytest"
    pytest_stand_in.write_text(
        f'#!/bin/sh\necho "pytest $GAINTUNE_CONTAINER_ENGINE $GAINTUNE_IMAGE $*" '
        f'>> "{folder}/calls.log"\nexit {pytest_code}\n'
    )
    pytest_stand_in.chmod(0o755)
    env = {
        **os.environ,
        "PATH": f"{folder}{os.pathsep}{os.environ['PATH']}",
        "GAINTUNE_CI_PYTEST": str(pytest_stand_in),
    }
    return subprocess.run(
        ["bash", str(SCRIPT)], env=env, capture_output=True, text=True, timeout=60
    )


def calls(folder: Path) -> list[str]:
    log = folder / "calls.log"
    return log.read_text().splitlines() if log.exists() else []


def test_no_engine_that_runs_is_a_note_not_a_failure(tmp_path: Path) -> None:
    """This machine's case: docker's client without a daemon (and podman the same)."""
    for name in ("podman", "docker"):
        engine(tmp_path, name, {"info": 1})
    done = run_script(tmp_path)
    assert done.returncode == 0, done.stderr
    assert "no container engine runs here" in done.stderr
    assert "`docker info` fails" in done.stderr and "tests/test_wheel.py stands in" in done.stderr
    assert calls(tmp_path) == ["podman info", "docker info"]  # nothing built, nothing run


def test_an_engine_that_runs_builds_the_image_and_tests_it(tmp_path: Path) -> None:
    engine(tmp_path, "podman", {"info": 1})
    engine(tmp_path, "docker", {"info": 0, "image": 0})
    done = run_script(tmp_path)
    assert done.returncode == 0, done.stderr
    made = calls(tmp_path)
    assert made[:3] == ["podman info", "docker info", "docker image inspect python:3.11-slim"]
    assert made[3] == "docker build --tag gaintune:ci ."
    assert made[4].startswith("pytest docker gaintune:ci ") and made[4].endswith(
        "tests/test_image.py"
    )


def test_an_engine_without_the_base_image_or_a_registry_is_a_note(tmp_path: Path) -> None:
    engine(tmp_path, "podman", {"info": 0, "image": 1, "pull": 125})
    done = run_script(tmp_path)
    assert done.returncode == 0, done.stderr
    assert "cannot pull the base image python:3.11-slim" in done.stderr
    assert "podman build" not in "\n".join(calls(tmp_path))


def test_a_build_that_fails_fails_ci(tmp_path: Path) -> None:
    engine(tmp_path, "podman", {"info": 0, "image": 0, "build": 1})
    assert run_script(tmp_path).returncode != 0
    assert not any(line.startswith("pytest") for line in calls(tmp_path))


def test_a_smoke_test_that_fails_fails_ci(tmp_path: Path) -> None:
    engine(tmp_path, "podman", {"info": 0, "image": 0})
    assert run_script(tmp_path, pytest_code=1).returncode == 1


def test_ci_runs_the_suite_then_the_image_step() -> None:
    lines = [line.strip() for line in (ROOT / ".ci" / "run").read_text().splitlines()]
    assert lines.index("make test") < lines.index(".ci/image")
    assert os.access(SCRIPT, os.X_OK)
