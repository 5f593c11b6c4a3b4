"""Controller registry: adding a controller is one module and one line here."""

from __future__ import annotations

from gaintune.sim.controllers import dosmc, ladrc, pid, ros2_pid, smc
from gaintune.sim.controllers._base import ControllerSpec, Gain, GainError
from gaintune.sim.errors import InputError, not_registered

CONTROLLERS: dict[str, ControllerSpec] = {
    spec.name: spec for spec in (pid.SPEC, smc.SPEC, ladrc.SPEC, dosmc.SPEC, ros2_pid.SPEC)
}
# the paper's four, which a study tunes when it does not name its controllers
PAPER_CONTROLLERS = ("pid", "smc", "ladrc", "dosmc")


def get_controller(name: str) -> ControllerSpec:
    """The controller registered under `name`."""
    try:
        return CONTROLLERS[name]
    except KeyError:
        message = not_registered(name, CONTROLLERS, kind="controllers")
        raise InputError(f"controller: {message}") from None


def parse_assignments(assignments: list[str]) -> dict[str, float]:
    """Gains (or other figures) given as `name=value` on a command line: `--set kp=300`."""
    values: dict[str, float] = {}
    for item in assignments:
        name, sep, value = item.partition("=")
        if not sep or not name:
            raise InputError(f"--set: expected name=value, got {item!r}")
        try:
            values[name.strip()] = float(value)
        except ValueError:
            raise InputError(f"--set {name}: {value!r} is not a number") from None
    return values


__all__ = [
    "CONTROLLERS",
    "PAPER_CONTROLLERS",
    "ControllerSpec",
    "Gain",
    "GainError",
    "get_controller",
    "parse_assignments",
]
