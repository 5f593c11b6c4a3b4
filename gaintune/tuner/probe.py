"""The perturbations a margin sweeps, and the probe that runs gain sets on perturbed
copies of one scenario and holds them to their nominal run (`tuner.survival`)."""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from gaintune.sim.controllers import ControllerSpec, get_controller
from gaintune.sim.errors import InputError
from gaintune.sim.grouped import simulate_each
from gaintune.sim.objective import ObjectiveWeights
from gaintune.sim.runner import SimResult, simulate
from gaintune.sim.scenario import Noise, Payload, Scenario, ScenarioError
from gaintune.tuner.survival import DEFAULT_SURVIVAL, Nominal, Survival, shortfall

DEFAULT_WEIGHTS = ObjectiveWeights()


@dataclass(frozen=True)
class Perturbation:
    """One scenario field moved away from its nominal value, by a number `x`."""

    name: str
    apply: Callable[[Scenario, float], Scenario]
    nominal: Callable[[Scenario], float]


def _extra_delay(sc: Scenario, steps: float) -> Scenario:
    return sc.replace(control_delay_steps=sc.control_delay_steps + round(steps))


def _payload(sc: Scenario, mass_kg: float) -> Scenario:
    if mass_kg <= 0.0:
        return sc.replace(payload=None)
    payload = sc.payload or Payload(t_s=0.0)
    return sc.replace(payload={**payload.model_dump(), "mass_kg": mass_kg})


def _position_snr(sc: Scenario, snr_db: float) -> Scenario:
    noise = sc.noise or Noise(position_snr_db=None, velocity_snr_db=None)
    return sc.replace(noise={**noise.model_dump(), "position_snr_db": snr_db})


PERTURBATIONS = {
    "delay": Perturbation("control_delay_steps", _extra_delay, lambda sc: 0.0),
    "actuator_gain": Perturbation(
        "actuator_gain", lambda sc, g: sc.replace(actuator_gain=g), lambda sc: sc.actuator_gain
    ),
    "inertia_mismatch": Perturbation(
        "inertia_mismatch",
        lambda sc, m: sc.replace(inertia_mismatch=m),
        lambda sc: sc.inertia_mismatch,
    ),
    "payload": Perturbation(
        "payload.mass_kg", _payload, lambda sc: sc.payload.mass_kg if sc.payload else 0.0
    ),
    "position_snr": Perturbation(
        "noise.position_snr_db",
        _position_snr,
        lambda sc: (
            sc.noise.position_snr_db
            if sc.noise is not None and sc.noise.position_snr_db is not None
            else math.inf
        ),
    ),
}


class Probe:
    """Simulates gain sets (B, n_gains) on perturbed copies of one scenario and holds
    them to their nominal run (simulated once, or given: the tuner has it already)."""

    def __init__(
        self,
        scenario: Scenario,
        controller: ControllerSpec,
        gains: np.ndarray,
        *,
        survival: Survival = DEFAULT_SURVIVAL,
        weights: ObjectiveWeights = DEFAULT_WEIGHTS,
        nominal_result: SimResult | None = None,
    ) -> None:
        self.scenario, self.controller, self.gains = scenario, controller, gains
        self.survival, self.weights = survival, weights
        self.result = nominal_result if nominal_result is not None else self.run(scenario)
        self.nominal = Nominal.of(self.result)

    @classmethod
    def of(cls, result: SimResult, survival: Survival) -> Probe:
        """A probe around a run already made (its scenario, controller and gains)."""
        spec = get_controller(result.controller)
        return cls(result.scenario, spec, result.gains, survival=survival, nominal_result=result)

    def run(self, scenario: Scenario, gains: np.ndarray | None = None) -> SimResult:
        chosen = self.gains if gains is None else gains
        return simulate(scenario, self.controller, chosen, weights=self.weights)

    def shortfall_at(self, perturbation: Perturbation, x: float) -> np.ndarray:
        """(B,) shortfall of every gain set with the field at x (0: still works)."""
        run = self.run(perturbed(perturbation, self.scenario, x))
        return shortfall(run, self.nominal, self.survival)


def perturbed(perturbation: Perturbation, scenario: Scenario, x: float) -> Scenario:
    """The scenario with the perturbation's field at x; InputError naming both if the
    scenario refuses that value."""
    try:
        return perturbation.apply(scenario, x)
    except ScenarioError as e:
        raise InputError(f"{perturbation.name} = {x:g}: {e}") from None


CheckPoint = tuple[SimResult, Perturbation, float]  # a run, a field, the value it checks


def shortfalls_at(points: Sequence[CheckPoint], survival: Survival) -> list[np.ndarray]:
    """Per point, what `Probe.of(run, survival).shortfall_at(perturbation, x)` gives, to
    the bit; the points of runs of one controller and gain set simulated in one
    `simulate_each`, whatever their scenarios."""
    batches: dict[tuple[str, tuple[int, ...], bytes], list[int]] = {}
    for i, (run, _, _) in enumerate(points):
        key = (run.controller, run.gains.shape, run.gains.tobytes())
        batches.setdefault(key, []).append(i)
    out: dict[int, np.ndarray] = {}
    nominals: dict[int, Nominal] = {}  # a run's, once for all its points
    for run, _, _ in points:
        if id(run) not in nominals:
            nominals[id(run)] = Nominal.of(run)
    for members in batches.values():
        first = points[members[0]][0]
        scenarios = [perturbed(points[i][1], points[i][0].scenario, points[i][2]) for i in members]
        spec = get_controller(first.controller)
        runs = simulate_each(scenarios, spec, first.gains, weights=DEFAULT_WEIGHTS)
        for i, run in zip(members, runs, strict=True):
            out[i] = shortfall(run, nominals[id(points[i][0])], survival)
    return [out[i] for i in range(len(points))]
