"""Robustness of a gain set: how much delay, actuator gain error, inertia error, payload
and measurement noise it survives on a scenario, and how sensitive it is to each gain
(`tuner.sensitivity`).

"Still works" (`tuner.survival.Survival`) compares a perturbed run with the nominal run
of the same gains on the same scenario: it did not diverge, it spends at most
`saturation_factor` times the nominal fraction of the run at the torque limit (or the
nominal plus `saturation_slack`, whichever is larger), its torque total variation is at
most `variation_factor` times the nominal, and its largest steady-state error stays
below `max_steady_error_deg` (or `steady_error_factor` times the nominal, if larger).

Each margin is a sweep of one scenario field away from its nominal value: a grid that
stops at the first value that fails, then a bisection between the last value that
worked and that one. Every point is one batched simulation over all the gain sets asked
about (`tuner.probe`, which the tuning constraints use too); the margin searches take
one gain set. A margin at the end of its grid is reported as reaching it (`at_limit`).

Where the field is the plant's (the delay, the actuator's gain error, the controllers'
inertia mismatch, the payload: `sim.plant_rows`), the whole grid is one simulation,
each point a sample on its own plant, and the walk reads where the first point fails;
the bisection runs a point at a time. A sample's results are those of its own run to
the bit, so the margins are the sequential walk's, from one kernel call where the walk
made one a point (a chunk of 16 lanes costs what one sample does). The grid's every
point is simulated, as the job's budget bounds it (`tuner.budget`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from gaintune.sim.controllers import ControllerSpec, get_controller
from gaintune.sim.errors import InputError
from gaintune.sim.objective import ObjectiveWeights
from gaintune.sim.parallel import kernel_threads
from gaintune.sim.runner import simulate_plants
from gaintune.sim.scenario import Scenario
from gaintune.tuner.probe import DEFAULT_WEIGHTS, PERTURBATIONS, Probe, perturbed
from gaintune.tuner.sensitivity import finite, sensitivity
from gaintune.tuner.survival import DEFAULT_SURVIVAL, Nominal, Survival, shortfall


@dataclass(frozen=True)
class Margin:
    """How far a field can move from nominal (`nominal`) with the gains still working:
    to `value`; `at_limit` when the sweep's end still worked (the margin is larger)."""

    value: float
    nominal: float
    at_limit: bool


def sweep_margin_at_once(
    survive: Callable[[Sequence[float]], np.ndarray],
    nominal: float,
    grid: Sequence[float],
    refine: int = 3,
    geometric: bool = True,
) -> Margin:
    """`sweep_margin`'s margin, with `survive` telling for many points at once whether
    each works: the whole grid in one call, then the bisection a point at a time."""
    works = np.asarray(survive(grid), dtype=bool) if grid else np.zeros(0, dtype=bool)
    failing = np.flatnonzero(~works)
    if failing.size == 0:
        return Margin(grid[-1] if grid else nominal, nominal, True)
    first = int(failing[0])
    last_good = grid[first - 1] if first else nominal
    return _bisect(
        lambda x: bool(survive([x])[0]),
        last_good,
        grid[first],
        nominal=nominal,
        refine=refine,
        geometric=geometric,
    )


def _bisect(
    survives: Callable[[float], bool],
    last_good: float,
    bad: float,
    *,
    nominal: float,
    refine: int,
    geometric: bool,
) -> Margin:
    """`refine` bisections (in log space if `geometric`) between a point that worked
    and one that failed."""
    for _ in range(refine):
        middle = math.sqrt(last_good * bad) if geometric else 0.5 * (last_good + bad)
        if survives(middle):
            last_good = middle
        else:
            bad = middle
    return Margin(last_good, nominal, False)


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
    return _bisect(survives, last_good, bad, nominal=nominal, refine=refine, geometric=geometric)


@dataclass(frozen=True, kw_only=True)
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


@dataclass(frozen=True, kw_only=True)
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


# the perturbations of a plant field (`sim.plant_rows.PLANT_FIELDS`): their points run
# side by side in one simulation, each sample its own plant
PLANT_PERTURBATIONS = ("delay", "actuator_gain", "inertia_mismatch", "payload")


def shortfalls(probe: Probe, scenarios: Sequence[Scenario]) -> np.ndarray:
    """(points, B): the shortfall of every gain set of the probe on each of the perturbed
    `scenarios` of a plant field, in one simulation (samples point-major; each point's
    figures are those of `probe.shortfall_at`, to the bit)."""
    batch, count = probe.gains.shape[0], len(scenarios)
    result = simulate_plants(
        scenarios,
        probe.controller,
        np.tile(probe.gains, (count, 1)),
        plant=np.repeat(np.arange(count), batch),
        weights=probe.weights,
    )
    held = (getattr(probe.nominal, f.name) for f in fields(Nominal))
    nominal = Nominal(*(np.tile(value, count) for value in held))
    return shortfall(result, nominal, probe.survival).reshape(count, batch)


def survival_at_once(probe: Probe, key: str) -> Callable[[Sequence[float]], np.ndarray]:
    """Whether the probe's (first) gain set works at each of many points of a plant
    field, in one simulation. A point the scenario cannot take (beyond a field's bounds)
    raises as `probe.shortfall_at` does, if a walk would reach it: unless a point
    before it fails."""
    perturbation = PERTURBATIONS[key]

    def survive(points: Sequence[float]) -> np.ndarray:
        scenarios: list[Scenario] = []
        refused: InputError | None = None
        for x in points:
            try:
                scenarios.append(perturbed(perturbation, probe.scenario, x))
            except InputError as e:  # the field's bounds, as probe.shortfall_at says them
                refused = e
                break
        works = np.zeros(len(points), dtype=bool)  # past a refused point: not reached
        if scenarios:
            works[: len(scenarios)] = shortfalls(probe, scenarios)[:, 0] == 0.0
        if refused is not None and works[: len(scenarios)].all():
            raise refused from None
        return works

    return survive


def delay_margin(probe: Probe, ranges: Ranges) -> tuple[int, bool]:
    """The largest extra delay (whole control periods) survived at every delay up to it."""
    extras = [float(x) for x in range(1, ranges.max_extra_delay_steps + 1)]
    failing = np.flatnonzero(~survival_at_once(probe, "delay")(extras))
    if failing.size:
        return int(failing[0]), False
    return ranges.max_extra_delay_steps, True


def field_margin(probe: Probe, key: str, grid: Sequence[float], geometric: bool = True) -> Margin:
    start = PERTURBATIONS[key].nominal(probe.scenario)
    if key in PLANT_PERTURBATIONS:
        return sweep_margin_at_once(survival_at_once(probe, key), start, grid, 3, geometric)
    perturbation = PERTURBATIONS[key]
    return sweep_margin(
        lambda x: bool(probe.shortfall_at(perturbation, x)[0] == 0.0), start, grid, 3, geometric
    )


def scenario_robustness(
    scenario: Scenario,
    controller: str | ControllerSpec,
    gains: Mapping[str, float],
    *,
    survival: Survival = DEFAULT_SURVIVAL,
    ranges: Ranges = Ranges(),
    weights: ObjectiveWeights = DEFAULT_WEIGHTS,
    tuned: Sequence[str] | None = None,
) -> ScenarioRobustness:
    """Every margin of one gain set on one scenario; the sensitivity table scales the
    gains in `tuned` (default: those the controller tunes by default)."""
    spec = get_controller(controller) if isinstance(controller, str) else controller
    probe = Probe(scenario, spec, spec.gain_matrix(dict(gains)), survival=survival, weights=weights)
    result, nominal = probe.result, probe.nominal
    figures: dict[str, float | bool | None] = {
        "objective": float(result.objective[0]),
        "success": bool(result.success[0]),
        "saturated_fraction": finite(float(nominal.saturated_fraction[0])),
        "chattering_nm": finite(float(nominal.chattering_nm[0])),
        "max_steady_error_deg": finite(float(nominal.max_steady_error_deg[0])),
    }
    if not result.success[0]:
        return ScenarioRobustness(
            scenario=scenario.name,
            nominal=figures,
            delay_margin_steps=None,
            delay_margin_ms=None,
            delay_at_limit=False,
            gain_margin_low=None,
            gain_margin_high=None,
            inertia_mismatch_low=None,
            inertia_mismatch_high=None,
            payload_kg=None,
            noise_floor_snr_db=None,
            sensitivity=sensitivity(probe, tuned),
        )
    done = run_all(_margin_tasks(probe, ranges, tuned))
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


def _margin_tasks(
    probe: Probe, ranges: Ranges, tuned: Sequence[str] | None
) -> dict[str, Callable[[], Any]]:
    """The independent sweeps of a gain set that works nominally, by name."""
    gain0, inertia0 = probe.scenario.actuator_gain, probe.scenario.inertia_mismatch
    return {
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
