"""The plant parameters an identification fits: each one's bounds, scale, unit, and
where it goes in the scenario (`Parameter`), for the output-error fit (`fit`) and the
torque regression (`regression`)."""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import KW_ONLY, dataclass

from gaintune.ident.gate import FitError
from gaintune.sim.scenario import Payload, Scenario


@dataclass(frozen=True)
class Bounded:
    """A fitted value's bounds and scale: where it lives in the fit's unit box."""

    name: str
    unit: str
    low: float
    high: float
    _: KW_ONLY
    log: bool

    def value(self, u: float) -> float:
        if self.log:
            return float(
                math.exp(math.log(self.low) + u * (math.log(self.high) - math.log(self.low)))
            )
        return self.low + u * (self.high - self.low)

    def unit_of(self, value: float) -> float:
        if self.log:
            return (math.log(value) - math.log(self.low)) / (
                math.log(self.high) - math.log(self.low)
            )
        return (value - self.low) / (self.high - self.low)


@dataclass(frozen=True, kw_only=True)
class Parameter(Bounded):
    """One fitted plant parameter of a joint: its bounds, scale and where it goes in the
    scenario."""

    apply: Callable[[Scenario, float], Scenario]
    read: Callable[[Scenario], float]  # the scenario's value: where the first start is
    # False: every start begins at the scenario's value (a nuisance parameter that the
    # log itself nearly gives, such as where it starts), not only the first
    random_start: bool = True


def with_friction(sc: Scenario, **change: float) -> Scenario:
    return sc.model_copy(update={"friction": sc.friction.model_copy(update=change)})


def with_payload_mass(sc: Scenario, mass_kg: float, frame: str) -> Scenario:
    # a payload held throughout the log; below a gram it is no payload
    payload = Payload(mass_kg=mass_kg, t_s=0.0, frame=frame) if mass_kg > 1e-3 else None
    return sc.model_copy(update={"payload": payload})


def simulated_friction(sc: Scenario) -> tuple[float, float]:
    """The friction the scenario simulates: its own, else the robot's defaults."""
    from gaintune.sim.robot import joint_drive, joint_index

    i = joint_index(sc.robot, sc.joint)
    coulomb, viscous, _ = joint_drive(
        sc.robot, i, sc.friction.coulomb_nm, sc.friction.viscous_nm_s, sc.torque_limit_nm
    )
    return coulomb, viscous


def _payload_mass(sc: Scenario) -> float:
    return sc.payload.mass_kg if sc.payload is not None else 0.0


def _coulomb(sc: Scenario) -> float:
    return simulated_friction(sc)[0]


def _viscous(sc: Scenario) -> float:
    return simulated_friction(sc)[1]


def parameters(base: Scenario, names: Sequence[str], torque_limit_nm: float) -> list[Parameter]:
    """The continuous parameters named in `--fit` (delay is enumerated apart), bounded
    by the joint's torque limit where they are torques."""
    frame = base.payload.frame if base.payload is not None else "tool0"
    tau = torque_limit_nm
    known = {
        p.name: p
        for p in (
            Parameter("coulomb", "Nm", 0.0, 0.5 * tau, log=False,
                      apply=lambda sc, v: with_friction(sc, coulomb_nm=v), read=_coulomb),
            Parameter("viscous", "Nm s/rad", 0.0, 2.0 * tau, log=False,
                      apply=lambda sc, v: with_friction(sc, viscous_nm_s=v), read=_viscous),
            Parameter("inertia_scale", "", 0.1, 10.0, log=True,
                      apply=lambda sc, v: sc.model_copy(update={"inertia_scale": v}),
                      read=lambda sc: sc.inertia_scale),
            Parameter("payload_mass", "kg", 0.0, 20.0, log=False,
                      apply=lambda sc, v: with_payload_mass(sc, v, frame), read=_payload_mass),
            Parameter("actuator", "", 0.2, 5.0, log=True,
                      apply=lambda sc, v: sc.model_copy(update={"actuator_gain": v}),
                      read=lambda sc: sc.actuator_gain),
        )
    }  # fmt: skip
    unknown = [n for n in names if n not in known and n != "delay"]
    if unknown:
        raise FitError(
            f"--fit: unknown parameter(s) {', '.join(unknown)}; "
            f"parameters: {', '.join([*known, 'delay'])}"
        )
    return [known[n] for n in known if n in names]
