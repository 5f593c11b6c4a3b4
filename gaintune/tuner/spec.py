"""What a tuning run is asked to do (`TuneSpec`): the controller, the scenarios, the
engine and its budget, the objective and constraints. A record that the stages of a run
(`tuner.evaluate`, `tuner.joints`, `tuner.tuning`) read; it imports none of them."""

from __future__ import annotations

import hashlib
import json
from collections.abc import Mapping
from dataclasses import KW_ONLY, dataclass, field
from typing import Any, Literal

from gaintune.sim.cache import source_hash
from gaintune.sim.errors import InputError
from gaintune.sim.objective import ObjectiveWeights
from gaintune.sim.robot import moving_joint_names
from gaintune.sim.scenario import Scenario
from gaintune.tuner.constraints import Constraint
from gaintune.tuner.executor_config import ExecutorConfig
from gaintune.tuner.optimizers import DEFAULT_OPTIMIZER
from gaintune.tuner.space import GainOverride
from gaintune.tuner.survival import Survival

Aggregate = Literal["mean", "worst", "cvar"]


@dataclass(frozen=True)
class TuneSpec:
    """What to tune, on what, with which engine and budget."""

    controller: str
    scenarios: tuple[Scenario, ...]
    _: KW_ONLY
    optimizer: str = DEFAULT_OPTIMIZER
    options: Mapping[str, Any] = field(default_factory=dict)
    particles: int = 16
    iterations: int = 10
    seed: int = 0
    weights: ObjectiveWeights = field(default_factory=ObjectiveWeights)
    aggregate: Aggregate = "mean"
    search_space: Mapping[str, GainOverride] = field(default_factory=dict)
    cvar_fraction: float = 0.2
    constraints: tuple[Constraint, ...] = ()
    survival: Survival = field(default_factory=Survival)
    validation: tuple[Scenario, ...] = ()  # scored on the best gains only
    # measure the best gains' margins on these scenarios (a study gives one per entry:
    # a matrix's base scenario), or on every training scenario if empty
    robustness: bool = False
    robustness_scenarios: tuple[Scenario, ...] = ()
    # where the closed loops run; not in the fingerprint: it never changes a result
    executor: ExecutorConfig = field(default_factory=ExecutorConfig)
    # one gain set for every simulated joint, or each moving joint its own, tuned one
    # joint at a time with the others held (`tuner.joints`)
    strategy: Literal["shared", "joint_by_joint", "per_joint"] = "shared"

    def __post_init__(self) -> None:
        if self.particles < 1:
            raise InputError("particles: must be at least 1")
        if self.iterations < 1:
            raise InputError("iterations: must be at least 1")
        if self.aggregate not in ("mean", "worst", "cvar"):
            raise InputError(f"objective.aggregate: {self.aggregate!r}; use mean, worst or cvar")
        if not 0.0 < self.cvar_fraction <= 1.0:
            raise InputError("objective.cvar_fraction: must lie in (0, 1]")

    @property
    def total_iterations(self) -> int:
        """Iterations of the whole run: per joint in a joint-by-joint run."""
        if self.strategy == "joint_by_joint":
            return self.iterations * len(moving_joints(self.scenarios))
        return self.iterations

    def scenario_hash(self) -> str:
        """sha256 of the scenarios' full content, in order."""
        payload = json.dumps([sc.model_dump(mode="json") for sc in self.scenarios], sort_keys=True)
        return hashlib.sha256(payload.encode()).hexdigest()

    def ranking(self) -> dict[str, Any] | None:
        """What, besides the scenarios and weights, orders candidates (None: plain J)."""
        if self.aggregate != "cvar" and not self.constraints:
            return None  # so that the runs of earlier versions keep their fingerprint
        return {
            "cvar_fraction": self.cvar_fraction if self.aggregate == "cvar" else None,
            "constraints": [[c.name, c.low, c.high] for c in self.constraints],
            "survival": self.survival.__dict__ if self.constraints else None,
        }

    def fingerprint(self) -> str:
        """Identifies a run for resuming; the iteration budget may grow on resume."""
        payload = {
            "controller": self.controller,
            "optimizer": self.optimizer,
            "options": {k: repr(v) for k, v in sorted(self.options.items())},
            "particles": self.particles,
            "seed": self.seed,
            "weights": self.weights.__dict__,
            "aggregate": self.aggregate,
            "space": {k: v.model_dump() for k, v in sorted(self.search_space.items())},
            "scenarios": self.scenario_hash(),
            "ranking": self.ranking(),
            "simulator": source_hash(),  # other physics: the history would not continue
        }
        if self.strategy != "shared":  # so that shared runs keep their fingerprint
            payload["strategy"] = self.strategy
        return hashlib.sha256(json.dumps(payload, sort_keys=True).encode()).hexdigest()


def arm_only(scenarios: tuple[Scenario, ...], strategy: str) -> None:
    """Every joint its own gains needs the arm: joint mode moves one joint."""
    if any(sc.mode != "arm" for sc in scenarios):
        raise InputError(f"strategy: {strategy} tunes arm scenarios (mode: arm) only")


def moving_joints(scenarios: tuple[Scenario, ...]) -> list[str]:
    """The joints a joint-by-joint run tunes, in the first scenario's order: moving in
    every scenario and not held by a scenario's own `fixed_gains`."""
    arm_only(scenarios, "joint_by_joint")
    per_scenario = [
        [n for n in moving_joint_names(sc.robot, sc.joints) if n not in sc.fixed_gains]
        for sc in scenarios
    ]
    order = [n for n in per_scenario[0] if all(n in other for other in per_scenario)]
    if not order:
        raise InputError("strategy: joint_by_joint: no joint moves in every scenario")
    return order
