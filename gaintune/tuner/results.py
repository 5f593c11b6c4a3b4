"""What a tuning run hands on to the stages after it (its checkpoint, the best-gain file,
the service's job row, the command line's tables): each finished iteration's record,
each joint's own run, and the run's result."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from gaintune.tuner.best_measures import Validation
from gaintune.tuner.constraints import ConstraintCheck
from gaintune.tuner.space import SearchSpace
from gaintune.tuner.spec import TuneSpec


@dataclass(frozen=True, kw_only=True)
class IterationRecord:
    """One finished iteration: the tuner's record, a job's history entry in the API."""

    iteration: int  # 1-based
    best_objective: float  # best so far
    iteration_best: float
    mean_objective: float
    failed: int  # candidates of this iteration that diverged or failed
    elapsed_s: float


@dataclass(frozen=True, kw_only=True)
class JointResult:
    """One joint's gains in a result tuned per joint. Joint by joint, the joint's own run:
    its J, its scenarios' metrics and its iterations too (the best-gain file's
    `joint_by_joint` block, in these fields' order). A per-joint run (one search space
    of joints x gains) has no run per joint: only the gains."""

    best_gains: dict[str, float]
    objective: float | None = None
    scenarios: dict[str, dict[str, Any]] | None = None
    iterations_done: int | None = None


@dataclass(kw_only=True)
class TuneResult:
    spec: TuneSpec
    space: SearchSpace
    best_gains: dict[str, float]
    best_objective: float
    scenario_metrics: dict[str, dict[str, Any]]
    history: list[IterationRecord]
    pareto: list[dict[str, Any]]
    iterations_done: int
    stopped_early: bool
    sim_seconds: float
    wall_seconds: float
    # the best gains against the constraints, on the held-out scenarios, and their
    # margins per scenario (`ScenarioRobustness.to_dict`: the best-gain file's form)
    constraints: ConstraintCheck | None = None
    validation: Validation | None = None
    robustness: dict[str, Any] | None = None
    robustness_seconds: float = 0.0  # measuring the margins of the best gains
    # joint by joint or per joint: each joint's gains (and run), in tuning order
    joint_results: dict[str, JointResult] | None = None
