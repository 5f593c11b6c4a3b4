"""A study file's form: the pydantic models its YAML validates against (`StudyFile` and
its blocks), before `tuner.study` loads its scenarios and builds the runs."""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    field_validator,
    model_validator,
)

from gaintune.sim.controllers import CONTROLLERS, PAPER_CONTROLLERS
from gaintune.sim.errors import not_registered
from gaintune.tuner.constraints import Bound, constraint_list
from gaintune.tuner.executor import DEFAULT_CHUNK_STEPS
from gaintune.tuner.executor_config import SCHEDULER_ADDRESS, ExecutorConfig
from gaintune.tuner.matrix import Vary
from gaintune.tuner.optimizers import DEFAULT_OPTIMIZER, OPTIMIZERS
from gaintune.tuner.space import GainOverride

NonNegative = Annotated[float, Field(ge=0.0, allow_inf_nan=False)]
Positive = Annotated[float, Field(gt=0.0, allow_inf_nan=False)]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class ScenarioFile(_Strict):
    file: str
    set: dict[str, Any] = Field(default_factory=dict)
    vary: Vary | None = None


class ExecutorSpec(_Strict):
    """Where the iterations' closed loops run (`tuner.executor`); never changes a result."""

    kind: Literal["local", "dask"] = "local"
    scheduler: str | None = Field(default=None, pattern=SCHEDULER_ADDRESS.pattern)
    chunk_steps: Annotated[int, Field(ge=1000)] = DEFAULT_CHUNK_STEPS

    @model_validator(mode="after")
    def _address_for_dask(self) -> ExecutorSpec:
        if self.kind == "dask" and self.scheduler is None:
            raise ValueError("scheduler: a Dask scheduler address, e.g. tcp://host:8786")
        return self

    def config(self) -> ExecutorConfig:
        return ExecutorConfig(self.kind, self.scheduler, self.chunk_steps)


class OptimizerSpec(_Strict):
    name: str = DEFAULT_OPTIMIZER
    particles: Annotated[int, Field(ge=1, le=10_000)] = 16
    iterations: Annotated[int, Field(ge=1, le=100_000)] = 10
    options: dict[str, Any] = Field(default_factory=dict)

    @field_validator("name")
    @classmethod
    def _registered(cls, name: str) -> str:
        if name not in OPTIMIZERS:
            raise ValueError(not_registered(name, OPTIMIZERS, kind="optimizers"))
        return name


class Weights(_Strict):
    rise_time: NonNegative = 1.0
    overshoot: NonNegative = 1.0
    steady_state_error: NonNegative = 1.0
    settling_time: NonNegative = 0.0
    saturation: NonNegative = 0.0
    chattering: NonNegative = 0.0
    rise_time_scale_s: Positive = 0.1
    overshoot_scale_pct: Positive = 1.0
    steady_state_error_scale_deg: Positive = 0.01
    settling_time_scale_s: Positive = 0.1
    chattering_scale_nm_per_s: Positive = 1000.0
    path_error: NonNegative = 1.0  # a trajectory reference's (`sim.objective`)
    goal_settling: NonNegative = 1.0
    path_error_scale_deg: Positive = 0.1
    goal_settling_scale_s: Positive = 0.1


class ObjectiveSpec(_Strict):
    weights: Weights = Field(default_factory=Weights)
    aggregate: Literal["mean", "worst", "cvar"] = "mean"
    # cvar: the mean of the worst fraction of the scenarios' J
    cvar_fraction: Annotated[float, Field(gt=0.0, le=1.0)] = 0.2


class SurvivalSpec(_Strict):
    """When perturbed gains still work (`tuner.survival.Survival`)."""

    saturation_factor: NonNegative = 2.0
    saturation_slack: NonNegative = 0.02
    variation_factor: NonNegative = 3.0
    max_steady_error_deg: NonNegative = 1.0
    steady_error_factor: NonNegative = 2.0


class Sweep(_Strict):
    """Evaluate the scenarios at each value of one field (dotted for nested fields)."""

    field: Literal[
        "inertia_mismatch",
        "control_delay_steps",
        "noise.position_snr_db",
        "noise.velocity_snr_db",
    ]
    values: list[Annotated[float, Field(allow_inf_nan=False)]] = Field(min_length=1)


ScenarioEntry = str | ScenarioFile | dict[str, Any]


class StudyFile(_Strict):
    name: str | None = None
    # an example-robot-data name or a URDF mapping (`sim.scenario.UrdfRobot`)
    robot: str | dict[str, Any] | None = None
    joint: str | int | None = None
    scenarios: list[ScenarioEntry] = Field(min_length=1)
    # scored on the best gains only, never seen by the optimiser
    validation: list[ScenarioEntry] = Field(default_factory=list)
    constraints: dict[str, Bound] = Field(default_factory=dict)
    survival: SurvivalSpec = Field(default_factory=SurvivalSpec)
    # measure the best gains' margins on each scenario (`gaintune robustness`)
    robustness: bool = True
    controllers: list[str] = Field(default_factory=lambda: list(PAPER_CONTROLLERS), min_length=1)
    # arm mode: one gain set for all simulated joints, or each moving joint its own,
    # tuned one at a time with the others held (`tuner.joints`)
    strategy: Literal["shared", "joint_by_joint", "per_joint"] = "shared"
    optimizer: OptimizerSpec = Field(default_factory=OptimizerSpec)
    executor: ExecutorSpec = Field(default_factory=ExecutorSpec)
    objective: ObjectiveSpec = Field(default_factory=ObjectiveSpec)
    seed: Annotated[int, Field(ge=0)] = 0
    search_space: dict[str, dict[str, GainOverride]] = Field(default_factory=dict)
    # for `gaintune report`: which of the paper's cases (or `delay`, a robustness check
    # of ours), where its gains come from
    case: Literal["nominal", "disturbance", "mismatch", "noise", "delay", "robustness"] | None = (
        None
    )
    gains_from: str | None = None
    sweep: Sweep | None = None
    stability_bound_deg: Positive = 1.0

    @field_validator("constraints")
    @classmethod
    def _known_constraints(cls, constraints: dict[str, Bound]) -> dict[str, Bound]:
        constraint_list(constraints)
        return constraints

    @field_validator("controllers")
    @classmethod
    def _known_controllers(cls, names: list[str]) -> list[str]:
        for name in names:
            if name not in CONTROLLERS:
                raise ValueError(not_registered(name, CONTROLLERS, kind="controllers"))
        return names
