"""The calibrated scenario as a file: its URDF, package and log paths written the way the
user named them, so that the file stays valid wherever it is read from (issue 24, item 6).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from gaintune.sim.scenario import Scenario


def portable_path(path: str | Path, folder: Path, written_absolute: set[Path]) -> str:
    """A path for a file written into `folder`, in the form the user gave it: one the
    user wrote absolute stays absolute (valid wherever the file moves); any other is
    relative to `folder`, so that the folder moves with what it refers to."""
    target = Path(path).resolve()
    if target in written_absolute:
        return str(target)
    return Path(os.path.relpath(target, folder.resolve())).as_posix()


def absolute_paths_written(scenario_file: Path, log: Path) -> set[Path]:
    """The files the user named by an absolute path: the log on the command line, the
    URDF and package folders in the scenario file."""
    from gaintune.sim.scenario import load_yaml

    written = {log.resolve()} if log.is_absolute() else set()
    robot = load_yaml(scenario_file).get("robot")
    if isinstance(robot, dict):
        given = [robot.get("urdf"), *(robot.get("package_dirs") or [])]
        written |= {
            Path(p).resolve() for p in given if isinstance(p, str) and Path(p).is_absolute()
        }
    return written


def portable(
    scenario: Scenario, folder: Path, written_absolute: set[Path] | None = None
) -> dict[str, Any]:
    """The scenario's fields as YAML data for a file in `folder`, its URDF, package and
    log paths written by `portable_path`."""
    absolute = written_absolute or set()
    document: dict[str, Any] = scenario.model_dump(mode="json")
    defaults = Scenario().model_dump(mode="json")
    # top-level fields at their defaults are left out; nested ones stay whole (a
    # reference keeps its `kind`)
    document = {k: v for k, v in document.items() if k == "name" or v != defaults.get(k)}
    robot = document.get("robot")
    if isinstance(robot, dict) and "urdf" in robot:
        robot["urdf"] = portable_path(robot["urdf"], folder, absolute)
        dirs = robot.get("package_dirs") or []
        robot["package_dirs"] = [portable_path(d, folder, absolute) for d in dirs]
        for key in [k for k, v in robot.items() if v in (None, [])]:
            del robot[key]
    calibration = document.get("calibration")
    if isinstance(calibration, dict):
        calibration["log"] = portable_path(calibration["log"], folder, absolute)
    return document
