"""Robustness of a gain set: how much delay, actuator gain error, inertia error, payload
and measurement noise it survives on a scenario, and how sensitive it is to each gain.

"Still works" (`Survival`) compares a perturbed run with the nominal run of the same
gains on the same scenario: it did not diverge, it spends at most `saturation_factor`
times the nominal fraction of the run at the torque limit (or the nominal plus
`saturation_slack`, whichever is larger), its torque total variation is at most
`variation_factor` times the nominal, and its largest steady-state error stays below
`max_steady_error_deg` (or `steady_error_factor` times the nominal, if larger).

Each margin is a sweep of one scenario field away from its nominal value: a grid that
stops at the first value that fails, then a bisection between the last value that
worked and that one. Every point is one batched simulation over all the gain sets asked
about (`survival_at`, which the tuning constraints use too); the margin searches take one
gain set. A margin at the end of its grid is reported as reaching it (`at_limit`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from gaintune.sim.controllers import ControllerSpec, get_controller
from gaintune.sim.errors import InputError
from gaintune.sim.objective import ObjectiveWeights
from gaintune.sim.parallel import kernel_threads
from gaintune.sim.runner import SimResult, simulate
from gaintune.sim.scenario import Noise, Payload, Scenario, ScenarioError

SENSITIVITY_FACTORS = (0.5, 0.8, 1.25, 2.0)
DEFAULT_WEIGHTS = ObjectiveWeights()


@dataclass(frozen=True)
class Survival:
    """When a perturbed run still works, relative to the nominal run of the same gains."""

    saturation_factor: float = 2.0
    saturation_slack: float = 0.02
    variation_factor: float = 3.0
    max_steady_error_deg: float = 1.0
    steady_error_factor: float = 2.0

    def __post_init__(self) -> None:
        for name, value in asdict(self).items():
            if not math.isfinite(value) or value < 0.0:
                raise InputError(f"survival.{name}: must be a finite number >= 0, got {value}")


@dataclass(frozen=True)
class Nominal:
    """The figures a perturbed run is held to, per gain set (B,)."""

    saturated_fraction: np.ndarray
    chattering_nm: np.ndarray
    max_steady_error_deg: np.ndarray
    success: np.ndarray

    @classmethod
    def of(cls, result: SimResult) -> Nominal:
        m = result.metrics
        return cls(
            m["saturated_fraction"], m["chattering_nm"], m["max_steady_error_deg"], result.success
        )


def shortfall(result: SimResult, nominal: Nominal, survival: Survival) -> np.ndarray:
    """How far each run (B,) is from still working: 0 where it works, else the sum of the
    relative excess over each allowance, plus 10 (and up to 10 more the earlier it
    failed) for a run that diverged. A nominal run that failed has nothing to hold to:
    every perturbed run of it falls short by 20."""
    m = result.metrics
    allowed_saturation = np.maximum(
        survival.saturation_factor * nominal.saturated_fraction,
        nominal.saturated_fraction + survival.saturation_slack,
    )
    allowed_variation = survival.variation_factor * nominal.chattering_nm + 1e-9
    allowed_error = np.maximum(
        survival.max_steady_error_deg, survival.steady_error_factor * nominal.max_steady_error_deg
    )

    def excess(value: np.ndarray, allowed: np.ndarray) -> np.ndarray:
        ratio = np.nan_to_num(value, nan=0.0) / np.maximum(allowed, 1e-12)
        return np.maximum(ratio - 1.0, 0.0)

    gap = (
        excess(m["saturated_fraction"], allowed_saturation)
        + excess(m["chattering_nm"], allowed_variation)
        + excess(m["max_steady_error_deg"], allowed_error)
    )
    early = 1.0 - np.clip(result.fail_time_s / result.scenario.duration_s, 0.0, 1.0)
    gap = np.where(result.success, gap, 10.0 + 10.0 * early)
    return np.where(nominal.success, np.nan_to_num(gap, nan=20.0, posinf=20.0), 20.0)


# -- the perturbations a margin sweeps --------------------------------------------------------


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
        survival: Survival = Survival(),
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
        return cls(result.scenario, spec, result.gains, survival, nominal_result=result)

    def run(self, scenario: Scenario, gains: np.ndarray | None = None) -> SimResult:
        chosen = self.gains if gains is None else gains
        return simulate(scenario, self.controller, chosen, weights=self.weights)

    def shortfall_at(self, perturbation: Perturbation, x: float) -> np.ndarray:
        """(B,) shortfall of every gain set with the field at x (0: still works)."""
        try:
            perturbed = perturbation.apply(self.scenario, x)
        except ScenarioError as e:
            raise InputError(f"{perturbation.name} = {x:g}: {e}") from None
        return shortfall(self.run(perturbed), self.nominal, self.survival)


@dataclass(frozen=True)
class Margin:
    """How far a field can move from nominal (`nominal`) with the gains still working:
    to `value`; `at_limit` when the sweep's end still worked (the margin is larger)."""

    value: float
    nominal: float
    at_limit: bool


def sweep_margin(
    survives: Callable[[float], bool],
    nominal: float,
    grid: Sequence[float],
    refine: int = 3,
    geometric: bool = True,
) -> Margin:
    """Walk `grid` (ordered away from `nominal`) until a point fails, then bisect (in
    log space if `geometric`) `refine` times between the last point that worked and it."""
    last_good = nominal
    for x in grid:
        if not survives(x):
            bad = x
            break
        last_good = x
    else:
        return Margin(last_good, nominal, True)
    for _ in range(refine):
        middle = math.sqrt(last_good * bad) if geometric else 0.5 * (last_good + bad)
        if survives(middle):
            last_good = middle
        else:
            bad = middle
    return Margin(last_good, nominal, False)


@dataclass(frozen=True)
class Ranges:
    """The sweeps' extents."""

    max_extra_delay_steps: int = 20
    gain_factor_max: float = 16.0
    inertia_factor_max: float = 16.0
    payload_max_kg: float = 5.0  # the UR5's rated payload
    payload_step_kg: float = 0.5
    snr_floor_db: float = 0.0
    snr_step_db: float = 10.0


def geometric_grid(start: float, factor_max: float, upward: bool) -> list[float]:
    """start x 2^(+-i/4) for i = 1.. up to `factor_max` (steps of about 19 %)."""
    count = round(4 * math.log2(factor_max))
    sign = 1.0 if upward else -1.0
    return [start * 2.0 ** (sign * i / 4) for i in range(1, count + 1)]


@dataclass(frozen=True)
class ScenarioRobustness:
    """The margins of one gain set on one scenario (None: the nominal run itself fails)."""

    scenario: str
    nominal: dict[str, float | bool | None]
    delay_margin_steps: int | None
    delay_margin_ms: float | None
    delay_at_limit: bool
    gain_margin_low: Margin | None
    gain_margin_high: Margin | None
    inertia_mismatch_low: Margin | None
    inertia_mismatch_high: Margin | None
    payload_kg: Margin | None
    noise_floor_snr_db: Margin | None
    sensitivity: dict[str, dict[str, dict[str, float | None] | None]]

    def to_dict(self) -> dict[str, Any]:
        def margin(m: Margin | None) -> dict[str, Any] | None:
            return None if m is None else {"value": float(m.value), "at_limit": bool(m.at_limit)}

        return {
            "nominal": self.nominal,
            "delay_margin": {
                "steps": self.delay_margin_steps,
                "ms": None if self.delay_margin_ms is None else float(self.delay_margin_ms),
                "at_limit": self.delay_at_limit,
            },
            "gain_margin": {
                "low": margin(self.gain_margin_low),
                "high": margin(self.gain_margin_high),
            },
            "inertia_mismatch": {
                "low": margin(self.inertia_mismatch_low),
                "high": margin(self.inertia_mismatch_high),
            },
            "payload_kg": margin(self.payload_kg),
            "noise_floor_snr_db": margin(self.noise_floor_snr_db),
            "sensitivity": self.sensitivity,
        }


def _finite(value: float) -> float | None:
    return float(value) if math.isfinite(value) else None


def delay_margin(probe: Probe, ranges: Ranges) -> tuple[int, bool]:
    """The largest extra delay (whole control periods) survived at every delay up to it."""
    perturbation = PERTURBATIONS["delay"]
    for extra in range(1, ranges.max_extra_delay_steps + 1):
        if probe.shortfall_at(perturbation, extra)[0] > 0.0:
            return extra - 1, False
    return ranges.max_extra_delay_steps, True


def field_margin(probe: Probe, key: str, grid: Sequence[float], geometric: bool = True) -> Margin:
    perturbation = PERTURBATIONS[key]
    start = perturbation.nominal(probe.scenario)
    return sweep_margin(
        lambda x: bool(probe.shortfall_at(perturbation, x)[0] == 0.0), start, grid, 3, geometric
    )


def sensitivity(
    probe: Probe, tuned: Sequence[str] | None = None
) -> dict[str, dict[str, dict[str, float | None] | None]]:
    """J and the largest steady-state error with each tuned gain scaled by each factor
    (the paper's claim 3, that DOSMC is insensitive to its parameters), in one batch. A
    scaled gain outside the controller's bounds is not simulated (None)."""
    spec, row = probe.controller, probe.gains[0]
    names = [g.name for g in spec.gains if g.tune] if tuned is None else list(tuned)
    cases: list[tuple[str, str, np.ndarray]] = []
    for i, gain in enumerate(spec.gains):
        if gain.name not in names:
            continue
        for factor in SENSITIVITY_FACTORS:
            scaled = row.copy()
            scaled[i] = row[i] * factor
            if gain.allows(scaled[i]):
                cases.append((gain.name, f"x{factor:g}", scaled))
    table: dict[str, dict[str, dict[str, float | None] | None]] = {
        g.name: {f"x{factor:g}": None for factor in SENSITIVITY_FACTORS}
        for g in spec.gains
        if g.name in names
    }
    if not cases:
        return table
    result = probe.run(probe.scenario, np.array([case[2] for case in cases]))
    errors = result.metrics["max_steady_error_deg"]
    for sample, (name, factor_key, _) in enumerate(cases):
        table[name][factor_key] = {
            "objective": float(result.objective[sample]),
            "max_steady_error_deg": _finite(float(errors[sample])),
        }
    return table


def scenario_robustness(
    scenario: Scenario,
    controller: str | ControllerSpec,
    gains: Mapping[str, float],
    survival: Survival = Survival(),
    ranges: Ranges = Ranges(),
    weights: ObjectiveWeights = DEFAULT_WEIGHTS,
    tuned: Sequence[str] | None = None,
) -> ScenarioRobustness:
    """Every margin of one gain set on one scenario; the sensitivity table scales the
    gains in `tuned` (default: those the controller tunes by default)."""
    spec = get_controller(controller) if isinstance(controller, str) else controller
    probe = Probe(scenario, spec, spec.gain_matrix(dict(gains)), survival, weights)
    result, nominal = probe.result, probe.nominal
    figures: dict[str, float | bool | None] = {
        "objective": float(result.objective[0]),
        "success": bool(result.success[0]),
        "saturated_fraction": _finite(float(nominal.saturated_fraction[0])),
        "chattering_nm": _finite(float(nominal.chattering_nm[0])),
        "max_steady_error_deg": _finite(float(nominal.max_steady_error_deg[0])),
    }
    if not result.success[0]:
        return ScenarioRobustness(
            scenario.name,
            figures,
            None,
            None,
            False,
            gain_margin_low=None,
            gain_margin_high=None,
            inertia_mismatch_low=None,
            inertia_mismatch_high=None,
            payload_kg=None,
            noise_floor_snr_db=None,
            sensitivity=sensitivity(probe, tuned),
        )
    gain0, inertia0 = scenario.actuator_gain, scenario.inertia_mismatch
    tasks: dict[str, Callable[[], Any]] = {
        "delay": lambda: delay_margin(probe, ranges),
        "gain_low": lambda: field_margin(
            probe, "actuator_gain", geometric_grid(gain0, ranges.gain_factor_max, False)
        ),
        "gain_high": lambda: field_margin(
            probe, "actuator_gain", geometric_grid(gain0, ranges.gain_factor_max, True)
        ),
        "inertia_low": lambda: field_margin(
            probe, "inertia_mismatch", geometric_grid(inertia0, ranges.inertia_factor_max, False)
        ),
        "inertia_high": lambda: field_margin(
            probe, "inertia_mismatch", geometric_grid(inertia0, ranges.inertia_factor_max, True)
        ),
        "payload": lambda: payload_margin(probe, ranges),
        "noise": lambda: noise_floor(probe, ranges),
        "sensitivity": lambda: sensitivity(probe, tuned),
    }
    done = run_all(tasks)
    steps, delay_limit = done["delay"]
    return ScenarioRobustness(
        scenario=scenario.name,
        nominal=figures,
        delay_margin_steps=steps,
        delay_margin_ms=steps * 1e3 / scenario.control_rate_hz,
        delay_at_limit=delay_limit,
        gain_margin_low=done["gain_low"],
        gain_margin_high=done["gain_high"],
        inertia_mismatch_low=done["inertia_low"],
        inertia_mismatch_high=done["inertia_high"],
        payload_kg=done["payload"],
        noise_floor_snr_db=done["noise"],
        sensitivity=done["sensitivity"],
    )


def payload_margin(probe: Probe, ranges: Ranges) -> Margin | None:
    """Up to `payload_max_kg` at the scenario's payload frame (tool0 without one); None
    for a robot without that frame."""
    start = PERTURBATIONS["payload"].nominal(probe.scenario)
    step = ranges.payload_step_kg
    grid = [float(m) for m in np.arange(start + step, ranges.payload_max_kg + 1e-9, step)]
    if not grid:
        return Margin(start, start, True)
    try:
        return field_margin(probe, "payload", grid, geometric=False)
    except InputError:
        return None


def noise_floor(probe: Probe, ranges: Ranges) -> Margin:
    """The lowest position SNR, in steps of `snr_step_db` from the scenario's (140 dB
    for a scenario without noise) down to `snr_floor_db`, then bisected."""
    start = PERTURBATIONS["position_snr"].nominal(probe.scenario)
    top = start if math.isfinite(start) else 140.0
    step = ranges.snr_step_db
    grid = [float(x) for x in np.arange(top - step, ranges.snr_floor_db - 1e-9, -step)]
    return field_margin(probe, "position_snr", grid, geometric=False)


def run_all(tasks: dict[str, Callable[[], Any]]) -> dict[str, Any]:
    """Run independent sweeps on as many threads as the kernels use (`sim.parallel`).
    The kernels release the GIL and are plain functions that any number of threads may
    call at once, and a one-gain-set run fills one chunk, so the threads do not compete
    for it."""
    workers = kernel_threads()
    if workers < 2:
        return {name: task() for name, task in tasks.items()}
    with ThreadPoolExecutor(max_workers=workers) as pool:
        futures = {name: pool.submit(task) for name, task in tasks.items()}
        return {name: future.result() for name, future in futures.items()}
