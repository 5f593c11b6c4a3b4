"""Gains given to a command in a file (`--gains`): a best-gain YAML or a plain mapping,
for `simulate`, `robustness` and `identify` alike."""

from __future__ import annotations

from pathlib import Path

from gaintune.sim.errors import InputError
from gaintune.sim.objective import ObjectiveWeights
from gaintune.sim.scenario import Scenario, load_yaml


def refuse_other_controller(file_controller: str | None, controller: str) -> None:
    """A gains file that names its controller runs only that controller."""
    if file_controller is not None and file_controller != controller:
        raise InputError(f"--gains: the file holds {file_controller} gains, not {controller} gains")


def load_gains_file(
    path: Path, joint: str | None
) -> tuple[str | None, dict[str, float], list[Scenario], ObjectiveWeights]:
    """(controller, gains, embedded scenarios, weights) of a best-gain or a plain gains file."""
    from gaintune.tuner.best_gains import read_best_gains, read_gains

    document = load_yaml(path)
    if isinstance(document, dict) and "format_version" in document:
        best = read_best_gains(path)
        return (
            best.controller,
            best.joint_gains(joint),
            list(best.scenarios.values()),
            best.weights,
        )
    controller, gains = read_gains(path, joint)
    return controller, gains, [], ObjectiveWeights()
