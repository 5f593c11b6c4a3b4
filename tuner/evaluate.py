"""The robust objective across scenarios: mean or worst case of per-scenario J.

One evaluation is one batched simulation per scenario over all candidates of an
iteration (the batch axis is the candidates; scenarios differ in length and plant, so
each has its own kernel call).
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from sim.blocks import Record
from sim.errors import InputError
from sim.objective import FAILURE_PENALTY, ObjectiveWeights
from sim.runner import SimResult, simulate
from sim.scenario import Scenario
from tuner.space import SearchSpace

Aggregate = Literal["mean", "worst"]
# NSGA-II's three objectives, each normalised by the weights' scales
OBJECTIVE_NAMES = ("rise_time", "overshoot", "steady_state_error")


@dataclass(frozen=True)
class Evaluation:
    objective: np.ndarray  # (n,) aggregated J
    per_scenario: np.ndarray  # (n, S) J_s
    components: np.ndarray  # (n, 3) normalised rise time, overshoot, steady-state error
    sim_seconds: float


@dataclass(frozen=True)
class Evaluator:
    space: SearchSpace
    scenarios: tuple[Scenario, ...]
    weights: ObjectiveWeights = field(default_factory=ObjectiveWeights)
    aggregate: Aggregate = "mean"

    def __post_init__(self) -> None:
        if not self.scenarios:
            raise InputError("scenarios: at least one scenario is needed")

    def simulate_all(self, gains: np.ndarray, record: Record = False) -> list[SimResult]:
        return [
            simulate(sc, self.space.controller, gains, weights=self.weights, record=record)
            for sc in self.scenarios
        ]

    def evaluate(self, unit: np.ndarray) -> Evaluation:
        start = time.perf_counter()
        results = self.simulate_all(self.space.to_gains(unit))
        took = time.perf_counter() - start
        per_scenario = np.column_stack([r.objective for r in results])
        if self.aggregate == "worst":
            objective = per_scenario.max(axis=1)
        else:
            objective = per_scenario.mean(axis=1)
        return Evaluation(objective, per_scenario, self.components(results), took)

    def components(self, results: Sequence[SimResult]) -> np.ndarray:
        """Normalised (t_r, M_p, e_ss), averaged over scenarios; failures get the penalty."""
        w = self.weights
        columns = []
        for key, scale in (
            ("rise_time_s", w.rise_time_scale_s),
            ("overshoot_pct", w.overshoot_scale_pct),
            ("steady_state_error_deg", w.steady_state_error_scale_deg),
        ):
            values = []
            for r in results:
                v = r.metrics[key] / scale
                if key != "steady_state_error_deg" and not r.has_steps:
                    continue  # a sine has no rise time or overshoot
                if key == "rise_time_s":
                    v = np.where(np.isnan(v), 2.0 * r.scenario.duration_s / scale, v)
                values.append(np.where(r.success & np.isfinite(v), v, FAILURE_PENALTY))
            columns.append(np.mean(values, axis=0) if values else np.zeros(results[0].success.size))
        return np.column_stack(columns)
