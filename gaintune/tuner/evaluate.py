"""The robust objective across scenarios: mean, worst case or CVaR of per-scenario J,
ranked by the study's hard constraints.

One evaluation is one batched simulation per scenario over all candidates of an
iteration (the batch axis is the candidates; scenarios differ in length and plant, so
each has its own kernel call), plus one per margin constraint's check point. Where
they run is the executor's business (`tuner.executor`: here, or chunks on a Dask
cluster); the numbers, and so everything below, are the same to the bit. Given an
`interrupt` callback the executor asks it between chunks of the iteration and abandons it
with `tuner.executor.IterationInterruptedError` (a cancel, a deadline, a shutdown).
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from gaintune.sim.blocks import Record
from gaintune.sim.errors import InputError
from gaintune.sim.objective import FAILURE_PENALTY, ObjectiveWeights
from gaintune.sim.runner import SimResult, simulate
from gaintune.sim.scenario import Scenario
from gaintune.tuner.constraints import Constraint, ConstraintReport, check_constraints, ranked
from gaintune.tuner.executor import Executor, Interrupt, LocalExecutor, ScenarioScore, Work
from gaintune.tuner.matrix import cvar
from gaintune.tuner.space import SearchSpace
from gaintune.tuner.spec import Aggregate, TuneSpec
from gaintune.tuner.survival import Survival

# NSGA-II's three objectives, each normalised by the weights' scales
OBJECTIVE_NAMES = ("rise_time", "overshoot", "steady_state_error")


@dataclass(frozen=True, kw_only=True)
class Evaluation:
    objective: np.ndarray  # (n,) ranked: aggregated J, or INFEASIBLE + violation
    per_scenario: np.ndarray  # (n, S) J_s
    components: np.ndarray  # (n, 3) normalised rise time, overshoot, steady-state error
    sim_seconds: float
    violation: np.ndarray  # (n,) 0 where every constraint holds
    aggregated: np.ndarray  # (n,) J before the constraints' ranking


@dataclass(frozen=True, kw_only=True)
class Evaluator:
    space: SearchSpace
    scenarios: tuple[Scenario, ...]
    weights: ObjectiveWeights = field(default_factory=ObjectiveWeights)
    aggregate: Aggregate = "mean"
    cvar_fraction: float = 0.2
    constraints: tuple[Constraint, ...] = ()
    survival: Survival = field(default_factory=Survival)
    executor: Executor = field(default_factory=LocalExecutor, compare=False)

    @classmethod
    def of(cls, spec: TuneSpec, space: SearchSpace, executor: Executor) -> Evaluator:
        """The evaluator of a run: its scenarios, objective and constraints."""
        return cls(
            space=space,
            scenarios=spec.scenarios,
            weights=spec.weights,
            aggregate=spec.aggregate,
            cvar_fraction=spec.cvar_fraction,
            constraints=spec.constraints,
            survival=spec.survival,
            executor=executor,
        )

    def __post_init__(self) -> None:
        if not self.scenarios:
            raise InputError("scenarios: at least one scenario is needed")

    def simulate_all(self, gains: np.ndarray, record: Record = False) -> list[SimResult]:
        return [
            simulate(sc, self.space.controller, gains, weights=self.weights, record=record)
            for sc in self.scenarios
        ]

    def evaluate(self, unit: np.ndarray, interrupt: Interrupt | None = None) -> Evaluation:
        """Score candidates (n, dims) in the unit box; IterationInterruptedError if
        `interrupt` answered True before the last chunk."""
        start = time.perf_counter()
        scores = self.executor.score(
            Work(
                controller=self.space.controller,
                scenarios=self.scenarios,
                gains=self.space.to_gains(unit),
                weights=self.weights,
                constraints=self.constraints,
                survival=self.survival,
            ),
            interrupt,
        )
        per_scenario = np.column_stack([s.objective for s in scores])
        objective = self.aggregated(per_scenario)
        violation = np.zeros(objective.shape)
        if self.constraints:
            # summed in the order check_constraints sums: constraint, then scenario
            named = list(zip(self.scenarios, scores, strict=True))
            violation = ConstraintReport(
                {c.name: {sc.name: s.misses[c.name] for sc, s in named} for c in self.constraints}
            ).violation
        took = time.perf_counter() - start
        return Evaluation(
            objective=ranked(objective, violation),
            per_scenario=per_scenario,
            components=self.components(scores),
            sim_seconds=took,
            violation=violation,
            aggregated=objective,
        )

    def aggregated(self, per_scenario: np.ndarray) -> np.ndarray:
        """J over the scenarios (n, S) -> (n,)."""
        if self.aggregate == "worst":
            return per_scenario.max(axis=1)
        if self.aggregate == "cvar":
            return cvar(per_scenario, self.cvar_fraction)
        return per_scenario.mean(axis=1)

    def check(self, results: Sequence[SimResult]) -> ConstraintReport:
        return check_constraints(self.constraints, results, self.survival)

    def components(self, scores: Sequence[ScenarioScore]) -> np.ndarray:
        """Normalised (t_r, M_p, e_ss), averaged over scenarios; failures get the penalty."""
        w = self.weights
        columns = []
        for key, scale in (
            ("rise_time_s", w.rise_time_scale_s),
            ("overshoot_pct", w.overshoot_scale_pct),
            ("steady_state_error_deg", w.steady_state_error_scale_deg),
        ):
            values = []
            for sc, score in zip(self.scenarios, scores, strict=True):
                v = score.metrics[key] / scale
                if key != "steady_state_error_deg" and not score.has_steps:
                    continue  # a sine has no rise time or overshoot
                if key == "rise_time_s":
                    v = np.where(np.isnan(v), 2.0 * sc.duration_s / scale, v)
                values.append(np.where(score.success & np.isfinite(v), v, FAILURE_PENALTY))
            columns.append(np.mean(values, axis=0) if values else np.zeros(scores[0].success.size))
        return np.column_stack(columns)
