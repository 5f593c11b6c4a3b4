"""Hard constraints on metrics and margins, and how they rank candidates.

    constraints:
      delay_margin_steps: {min: 2}       # a margin: checked by simulating at its bound
      saturated_fraction: {max: 0.02}    # a metric: on every training scenario
      gain_margin_high: {min: 2}

A candidate that violates a constraint ranks after every candidate that satisfies all of
them, ordered by how far it misses (MATLAB systune's hard goals): its ranked score is
INFEASIBLE + violation, above any J a feasible candidate can have (a failed run scores at
most 2 x FAILURE_PENALTY). NSGA-II gets the violation through Optuna's constraints_func
instead, which applies the same rule to its dominance.

A margin constraint holds on a scenario when the gains still work (`tuner.robustness`)
with the field at the bound (and, for the delay, at every whole period up to it); its
miss is the shortfall there. A metric constraint's miss is its excess relative to the
bound (a failed run misses by 10).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Annotated, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

from gaintune.sim.metrics import METRIC_KEYS
from gaintune.sim.objective import FAILURE_PENALTY
from gaintune.sim.runner import SimResult
from gaintune.sim.scenario import Scenario
from gaintune.sim.tracking import TRACKING_KEYS
from gaintune.tuner.probe import PERTURBATIONS, shortfalls_at
from gaintune.tuner.survival import Survival

INFEASIBLE = 10.0 * FAILURE_PENALTY

# margin name -> (the perturbation it moves, the bound it takes: min or max)
MARGINS: dict[str, tuple[str, Literal["min", "max"]]] = {
    "delay_margin_steps": ("delay", "min"),
    "delay_margin_ms": ("delay", "min"),
    "gain_margin_high": ("actuator_gain", "min"),
    "gain_margin_low": ("actuator_gain", "max"),
    "inertia_mismatch_high": ("inertia_mismatch", "min"),
    "inertia_mismatch_low": ("inertia_mismatch", "max"),
    "payload_kg": ("payload", "min"),
    "noise_floor_snr_db": ("position_snr", "max"),
}
METRICS = (*METRIC_KEYS, *TRACKING_KEYS, "objective")

Number = Annotated[float, Field(allow_inf_nan=False)]


class Bound(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)
    min: Number | None = None
    max: Number | None = None

    @model_validator(mode="after")
    def _some(self) -> Bound:
        if self.min is None and self.max is None:
            raise ValueError("give min, max or both")
        if self.min is not None and self.max is not None and self.max < self.min:
            raise ValueError("max must be at least min")
        return self


@dataclass(frozen=True)
class Constraint:
    name: str  # a metric (`METRICS`) or a margin (`MARGINS`)
    low: float | None
    high: float | None

    @property
    def is_margin(self) -> bool:
        return self.name in MARGINS


def constraint_list(spec: Mapping[str, Bound]) -> tuple[Constraint, ...]:
    """Validated constraints; ValueError names a constraint that cannot be applied."""
    out = []
    for name, bound in spec.items():
        if name in MARGINS:
            side = MARGINS[name][1]
            given = bound.min if side == "min" else bound.max
            other = bound.max if side == "min" else bound.min
            if given is None or other is not None:
                raise ValueError(f"{name}: a margin takes {side} only")
        elif name not in METRICS:
            raise ValueError(
                f"{name}: not a metric or margin; metrics: {', '.join(METRICS)}; "
                f"margins: {', '.join(MARGINS)}"
            )
        out.append(Constraint(name, bound.min, bound.max))
    return tuple(out)


def _relative_miss(value: np.ndarray, bound: float, side: Literal["min", "max"]) -> np.ndarray:
    gap = (value - bound) if side == "max" else (bound - value)
    miss = np.maximum(gap, 0.0) / max(abs(bound), 1e-6)
    return np.where(np.isfinite(value), miss, 10.0)


def metric_miss(result: SimResult, constraint: Constraint) -> np.ndarray:
    values = result.objective if constraint.name == "objective" else result.metrics[constraint.name]
    miss = np.zeros(values.shape)
    if constraint.low is not None:
        miss = miss + _relative_miss(values, constraint.low, "min")
    if constraint.high is not None:
        miss = miss + _relative_miss(values, constraint.high, "max")
    return miss


def margin_points(constraint: Constraint, scenario: Scenario) -> list[float]:
    """Where a margin constraint is checked: the field's values (delays: every period)."""
    key, side = MARGINS[constraint.name]
    bound = constraint.low if side == "min" else constraint.high
    assert bound is not None
    if constraint.name == "delay_margin_steps":
        return [float(d) for d in range(1, math.ceil(bound - 1e-9) + 1)]
    if constraint.name == "delay_margin_ms":
        steps = math.ceil(bound / (scenario.step_s * 1e3) - 1e-9)
        return [float(d) for d in range(1, steps + 1)]
    nominal = PERTURBATIONS[key].nominal(scenario)
    if key in ("actuator_gain", "inertia_mismatch"):
        return [nominal * bound]  # the bound is a factor on the scenario's value
    return [bound]


@dataclass(frozen=True)
class ConstraintReport:
    """Misses per candidate (n,), per constraint and training scenario."""

    misses: dict[str, dict[str, np.ndarray]]

    @property
    def violation(self) -> np.ndarray:
        total: np.ndarray | None = None
        for per_scenario in self.misses.values():
            for miss in per_scenario.values():
                total = miss if total is None else total + miss
        assert total is not None
        return total

    def of(self, i: int) -> ConstraintCheck:
        """Candidate i: whether it satisfies every constraint, and each miss."""
        return ConstraintCheck(
            satisfied=bool(self.violation[i] == 0.0),
            violation=float(self.violation[i]),
            misses={
                name: {sc: float(m[i]) for sc, m in per.items()}
                for name, per in self.misses.items()
            },
        )


@dataclass(frozen=True, kw_only=True)
class ConstraintCheck:
    """One gain set against the constraints: whether it meets all of them, its total
    violation, and each constraint's miss per training scenario (0 where it holds). As
    a mapping (`asdict`, in this order): the best-gain file's and a job result's
    `constraints`."""

    satisfied: bool
    violation: float
    misses: dict[str, dict[str, float]]


def check_constraints(
    constraints: Sequence[Constraint],
    results: Sequence[SimResult],
    survival: Survival,
) -> ConstraintReport:
    """Every constraint on every scenario of `results`, keyed by the scenarios' names."""
    misses: dict[str, dict[str, np.ndarray]] = {c.name: {} for c in constraints}
    per_result = constraint_misses(constraints, results, survival)
    for result, missed in zip(results, per_result, strict=True):
        for name, miss in missed.items():
            misses[name][result.scenario.name] = miss
    return ConstraintReport(misses)


def constraint_misses(
    constraints: Sequence[Constraint],
    results: Sequence[SimResult],
    survival: Survival,
) -> list[dict[str, np.ndarray]]:
    """Per result, each constraint's (B,) miss. A margin's is the sum over its check
    points of `Probe.of(result, survival).shortfall_at(...)`, to the bit, but every
    check point of every result is simulated together, a kernel call per group of plants
    and gain sets (`tuner.probe.shortfalls_at`) rather than a run per scenario and point
    (a delay margin of 2 periods on a matrix of 64 scenarios: 128 runs)."""
    points = [
        (result, PERTURBATIONS[MARGINS[constraint.name][0]], x)
        for result in results
        for constraint in constraints
        if constraint.is_margin
        for x in margin_points(constraint, result.scenario)
    ]
    shortfalls = iter(shortfalls_at(points, survival))
    out = []
    for result in results:
        missed = {}
        for constraint in constraints:
            if not constraint.is_margin:
                missed[constraint.name] = metric_miss(result, constraint)
                continue
            miss = np.zeros(result.gains.shape[0])  # summed point by point, in their order
            for _ in margin_points(constraint, result.scenario):
                miss = miss + next(shortfalls)
            missed[constraint.name] = miss
        out.append(missed)
    return out


def ranked(objective: np.ndarray, violation: np.ndarray) -> np.ndarray:
    """J where every constraint holds, else INFEASIBLE + violation (ranks after all)."""
    return np.where(violation > 0.0, INFEASIBLE + violation, objective)
