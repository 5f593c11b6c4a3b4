"""One set of candidates on many scenarios, each scenario's result as `simulate` gives it,
but the scenarios that differ only in their plants (a robust study's matrix: inertia,
payload, friction, actuator gain, delay) side by side in one kernel call
(`simulate_plants`: a lane per candidate and plant).

A call per group instead of one per scenario: each call builds its plant, its tables and
its result in Python, which for a tuning iteration's few dozen candidates costs more than
the lanes themselves (`benchmarks/matrix_scoring.py`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace

import numpy as np

from gaintune.sim.controllers import ControllerSpec, get_controller
from gaintune.sim.objective import ObjectiveWeights
from gaintune.sim.plant_rows import shared_scenario
from gaintune.sim.result import SimResult
from gaintune.sim.runner import DEFAULT_WEIGHTS, simulate, simulate_plants
from gaintune.sim.scenario import Scenario


def plant_groups(scenarios: Sequence[Scenario]) -> list[list[int]]:
    """The scenarios' indices grouped by what `simulate_plants` needs its plants to share:
    joint mode, every field but the plant's and the name, and the step that takes up a
    payload. Arm-mode scenarios stand alone; groups in order of their first scenario.

    Keyed by the shared fields' JSON, so that a matrix of many distinct scenarios groups
    in linear time (comparing models pairwise took 357 ms for 256 of them); fields that
    serialise alike are alike, and `simulate_plants` checks the models themselves."""
    groups: dict[tuple[str, int | None] | int, list[int]] = {}
    for i, scenario in enumerate(scenarios):
        groups.setdefault(_shared(scenario, i), []).append(i)
    return list(groups.values())


def _shared(scenario: Scenario, index: int) -> tuple[str, int | None] | int:
    """What a scenario's group shares, or its own index where it can share nothing."""
    if scenario.mode != "joint":
        return index
    payload_step = scenario.payload_physics_step if scenario.payload is not None else None
    shared = shared_scenario(scenario).model_copy(update={"name": ""})
    return shared.model_dump_json(), payload_step


def simulate_each(
    scenarios: Sequence[Scenario],
    controller: str | ControllerSpec,
    gains: np.ndarray,
    *,
    weights: ObjectiveWeights = DEFAULT_WEIGHTS,
) -> list[SimResult]:
    """`[simulate(sc, controller, gains, weights=weights) for sc in scenarios]`, the same
    to the bit, with a kernel call per group of `plant_groups` rather than per scenario.
    Nothing is recorded (tracking metrics are computed as `simulate` computes them)."""
    spec = get_controller(controller) if isinstance(controller, str) else controller
    if gains.ndim != 2:  # an arm's per-joint gains: arm-mode scenarios stand alone anyway
        return [simulate(sc, spec, gains, weights=weights) for sc in scenarios]
    n = gains.shape[0]
    results: dict[int, SimResult] = {}
    for group in plant_groups(scenarios):
        if len(group) == 1:
            results[group[0]] = simulate(scenarios[group[0]], spec, gains, weights=weights)
            continue
        together = simulate_plants(
            [scenarios[i] for i in group],
            spec,
            np.tile(gains, (len(group), 1)),
            plant=np.repeat(np.arange(len(group)), n),
            weights=weights,
        )
        for k, i in enumerate(group):
            results[i] = samples(together, k * n, (k + 1) * n, scenarios[i])
    return [results[i] for i in range(len(scenarios))]


def samples(result: SimResult, start: int, stop: int, scenario: Scenario) -> SimResult:
    """Samples [start, stop) of a joint-mode run as a run of their own, of `scenario`."""
    rows = np.flatnonzero((result.recorded >= start) & (result.recorded < stop))
    return replace(
        result,
        scenario=scenario,
        gains=result.gains[start:stop],
        error_rad=None if result.error_rad is None else result.error_rad[rows],
        torque_nm=None if result.torque_nm is None else result.torque_nm[rows],
        metrics={key: values[start:stop] for key, values in result.metrics.items()},
        success=result.success[start:stop],
        fail_time_s=result.fail_time_s[start:stop],
        objective=result.objective[start:stop],
        message=result.message[start:stop],
        recorded=result.recorded[rows] - start,
    )
