"""Controller registry: adding a controller is one module and one line here."""

from __future__ import annotations

from sim.controllers import dosmc, ladrc, pid, smc
from sim.controllers._base import ControllerSpec, Gain, GainError
from sim.errors import InputError

CONTROLLERS: dict[str, ControllerSpec] = {
    spec.name: spec for spec in (pid.SPEC, smc.SPEC, ladrc.SPEC, dosmc.SPEC)
}


def get_controller(name: str) -> ControllerSpec:
    """The controller registered under `name`."""
    try:
        return CONTROLLERS[name]
    except KeyError:
        raise InputError(
            f"controller: {name!r} is not registered; controllers: {', '.join(CONTROLLERS)}"
        ) from None


__all__ = ["CONTROLLERS", "ControllerSpec", "Gain", "GainError", "get_controller"]
