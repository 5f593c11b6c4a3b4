"""HTTP schemas, per resource: JobCreate, JobPublic, JobsPublic, ... (apart from the ORM)."""

from __future__ import annotations

import datetime as dt
from typing import TYPE_CHECKING, Annotated, Any, Literal, TypeAlias

from pydantic import BaseModel, ConfigDict, Field, create_model, field_validator, model_validator

from gaintune.api.models import Job, JobState, Robot
from gaintune.sim.controllers import CONTROLLERS, Gain
from gaintune.sim.errors import not_registered
from gaintune.tuner.optimizers import OPTIMIZERS
from gaintune.tuner.results import IterationRecord
from gaintune.tuner.space import GainOverride
from gaintune.tuner.study_file import Weights

Finite = Annotated[float, Field(allow_inf_nan=False)]
# a study's name: folders and a file under the studies folder, no `..`, no control bytes
STUDY_NAME = r"^[A-Za-z0-9_][A-Za-z0-9_.-]*(/[A-Za-z0-9_][A-Za-z0-9_.-]*)*$"
STUDY_NAME_CHARS = 200


def _overrides(model: type[BaseModel]) -> type[BaseModel]:
    """`model`'s fields, each optional with its own constraints: what a request may
    override, so that a wrong one is a 422 naming `<field>.<name>` in the request."""
    fields: dict[str, Any] = {
        name: (Annotated[(info.annotation, *info.metadata)] | None, None)
        for name, info in model.model_fields.items()
    }
    return create_model(
        f"{model.__name__}Override", __config__=ConfigDict(extra="forbid"), **fields
    )


# the study file's weights and scales (tuner.study_file.Weights), any of them
if TYPE_CHECKING:
    WeightsOverride: TypeAlias = BaseModel
else:
    WeightsOverride = _overrides(Weights)


class JobCreate(BaseModel):
    """A tuning job: a controller on a study (by name) or on inline scenarios."""

    model_config = ConfigDict(
        extra="forbid",
        json_schema_extra={
            "examples": [
                {
                    "controller": "pid",
                    "study": "examples/quick",
                    "optimizer": "pso",
                    "iterations": 4,
                    "particles": 8,
                    "seed": 1,
                }
            ]
        },
    )

    controller: str = Field(description="pid, smc, ladrc or dosmc")
    study: str | None = Field(
        default=None,
        max_length=STUDY_NAME_CHARS,
        pattern=STUDY_NAME,
        description="a study under studies/, no .yaml (GET /scenarios lists them)",
    )
    scenarios: list[dict[str, Any]] | None = Field(
        default=None, min_length=1, max_length=32, description="inline scenario mappings"
    )
    robot: str | None = Field(
        default=None,
        min_length=1,
        max_length=100,
        description="every scenario's robot: an example-robot-data name or an uploaded "
        "robot's id (POST /robots)",
    )
    optimizer: str | None = Field(default=None, description="pso, tpe, cmaes, gp or nsga2")
    iterations: Annotated[int, Field(ge=1, le=100_000)] | None = None
    particles: Annotated[int, Field(ge=1, le=10_000)] | None = None
    seed: Annotated[int, Field(ge=0, le=2**32 - 1)] | None = None
    weights: WeightsOverride | None = Field(
        default=None, description="objective weights and scales over the study's"
    )
    aggregate: Literal["mean", "worst", "cvar"] | None = None
    cvar_fraction: Annotated[float, Field(gt=0.0, le=1.0)] | None = None
    options: dict[str, Any] | None = None
    search_space: dict[str, GainOverride] | None = None
    constraints: dict[str, dict[str, Finite]] | None = Field(
        default=None, description="hard bounds on metrics and margins, as in a study file"
    )
    validation: list[dict[str, Any]] | None = Field(
        default=None, max_length=32, description="held-out inline scenarios, as in a study"
    )
    survival: dict[str, Finite] | None = Field(
        default=None, description='what "still works" means for margins and constraints'
    )
    robustness: bool | None = Field(
        default=None, description="measure the best gains' margins (default: yes)"
    )
    strategy: Literal["shared", "joint_by_joint", "per_joint"] | None = Field(
        default=None,
        description="arm mode: each moving joint its own gains, one joint at a time "
        "(joint_by_joint) or all at once (per_joint)",
    )

    @field_validator("controller")
    @classmethod
    def _known_controller(cls, name: str) -> str:
        if name not in CONTROLLERS:
            raise ValueError(not_registered(name, CONTROLLERS, kind="controllers"))
        return name

    @field_validator("optimizer")
    @classmethod
    def _known_optimizer(cls, name: str | None) -> str | None:
        if name is not None and name not in OPTIMIZERS:
            raise ValueError(not_registered(name, OPTIMIZERS, kind="optimizers"))
        return name

    @model_validator(mode="after")
    def _one_source(self) -> JobCreate:
        if (self.study is None) == (self.scenarios is None):
            raise ValueError("give exactly one of study or scenarios")
        return self


class Progress(BaseModel):
    iteration: int
    total: int


class JobPublic(BaseModel):
    id: str
    state: JobState
    controller: str
    optimizer: str
    progress: Progress
    particles: int | None = Field(description="candidates per iteration (None: stored before)")
    best_objective: float | None
    attempts: int
    worker: str | None
    cancel_requested: bool
    phase: str | None = Field(
        default=None,
        description="what a running job's worker is doing when it is not iterating: "
        "'compiling the dosmc joint kernel (...)'; None otherwise",
    )
    created_at: dt.datetime
    started_at: dt.datetime | None
    finished_at: dt.datetime | None
    error: str | None
    request: dict[str, Any]

    @classmethod
    def of(cls, job: Job) -> JobPublic:
        def utc(t: dt.datetime | None) -> dt.datetime | None:
            return None if t is None else t.replace(tzinfo=dt.UTC)  # stored as naive UTC

        return cls(
            id=job.id,
            state=job.state,
            controller=job.controller,
            optimizer=job.optimizer,
            progress=Progress(iteration=job.iteration, total=job.total_iterations),
            particles=job.particles,
            best_objective=job.best_objective,
            attempts=job.attempts,
            worker=job.lease_owner,
            cancel_requested=job.cancel_requested,
            phase=job.phase if job.state == JobState.RUNNING else None,
            created_at=job.created_at.replace(tzinfo=dt.UTC),
            started_at=utc(job.started_at),
            finished_at=utc(job.finished_at),
            error=job.error,
            request=job.request,
        )


class JobsPublic(BaseModel):
    data: list[JobPublic]
    count: int


class RobotPublic(BaseModel):
    """An uploaded URDF: name a job's robot by its `id` (the sha256 of the file)."""

    id: str = Field(description="sha256 of the URDF's bytes; a job's `robot`")
    name: str
    size_bytes: int
    joints: list[str] = Field(description="the moving single-axis joints")
    mass_kg: float = Field(description="the links' total mass")
    created_at: dt.datetime

    @classmethod
    def of(cls, robot: Robot) -> RobotPublic:
        return cls(
            id=robot.id,
            name=robot.name,
            size_bytes=robot.size_bytes,
            joints=list(robot.joints),
            mass_kg=robot.mass_kg,
            created_at=robot.created_at,
        )


class JobResult(BaseModel):
    """What a finished job keeps as its result (the job row's `result`)."""

    best_gains: dict[str, float]
    best_objective: float
    scenarios: dict[str, dict[str, Any]]
    pareto_front: list[dict[str, Any]]
    iterations_done: int
    stopped_early: bool
    # the best gains against the study's constraints, on its held-out scenarios, and
    # their margins per scenario (`gaintune robustness`); None where the study has none
    constraints: dict[str, Any] | None = None
    validation: dict[str, Any] | None = None
    robustness: dict[str, Any] | None = None


class ResultPublic(JobResult):
    id: str
    state: JobState
    controller: str


class HistoryPublic(BaseModel):
    data: list[IterationRecord]  # the tuner's own record of each iteration
    count: int


class Trace(BaseModel):
    """One joint's recorded run, thinned to the points of `time_s`; None after a failure."""

    reference_rad: list[float | None]
    position_rad: list[float | None]
    torque_nm: list[float | None]
    torque_limit_nm: float = Field(
        description="the symmetric limit on the torque command (+-), as the simulation applied it"
    )


class ScenarioResponse(BaseModel):
    name: str
    role: Literal["training", "validation"]
    mode: str
    robot: str
    joint: str
    time_s: list[float]
    trace: Trace = Field(description="the scenario's joint (arm mode: the tuned one)")
    joints: dict[str, Trace] | None = Field(description="arm mode: every moving joint")
    metrics: dict[str, Any] = Field(description="of this re-simulation; equal to the result's")


class ResponsesPublic(BaseModel):
    id: str
    controller: str
    gains: dict[str, float]
    max_points: int
    scenarios: list[ScenarioResponse]


class StudySettings(BaseModel):
    """What a job on a study runs with where its request leaves a field out."""

    optimizer: str
    iterations: int = Field(description="per tuned joint when the strategy tunes one at a time")
    particles: int
    seed: int
    strategy: str
    weights: dict[str, float]
    controllers: list[str]
    robustness: bool


class ControllerPublic(BaseModel):
    name: str
    title: str
    gains: list[Gain]  # the controller's own declarations
    # its law is control_toolbox's PID: its gains download as ros2_control parameters
    ros2_control: bool


class Health(BaseModel):
    status: Literal["ok"]
    database: str
    jobs: dict[str, int]
