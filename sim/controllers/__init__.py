"""Controller registry: adding a controller is one module and one line here."""

from __future__ import annotations

from sim.controllers import dosmc, ladrc, pid, ros2_pid, smc
from sim.controllers._base import ControllerSpec, Gain, GainError
from sim.errors import InputError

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
        raise InputError(
            f"controller: {name!r} is not registered; controllers: {', '.join(CONTROLLERS)}"
        ) from None


__all__ = [
    "CONTROLLERS",
    "PAPER_CONTROLLERS",
    "ControllerSpec",
    "Gain",
    "GainError",
    "get_controller",
]
