"""Scenario description: robot, joint, reference, disturbances, actuator, noise, duration.

A scenario is data (pydantic, loadable from YAML); validation errors name the field.
Reference angles are relative to the joint's home angle; the joint starts at rest at the
reference's level before its start (home + offset), or where `initial_state` says, the
other joints stay at home.
"""

from __future__ import annotations

import itertools
import math
from pathlib import Path
from typing import Annotated, Any, Literal

import yaml
from pydantic import Field, ValidationError, model_validator

from gaintune.sim.calibration import Calibration
from gaintune.sim.errors import InputError
from gaintune.sim.strict import Strict as _Strict

PositiveFloat = Annotated[float, Field(gt=0.0, allow_inf_nan=False)]
FiniteFloat = Annotated[float, Field(allow_inf_nan=False)]
NonNegativeFloat = Annotated[float, Field(ge=0.0, allow_inf_nan=False)]


class ScenarioError(InputError):
    """A scenario file or mapping that does not validate; the message names the field."""


class StepReference(_Strict):
    kind: Literal["step"] = "step"
    amplitude_rad: FiniteFloat = 1.0
    start_s: NonNegativeFloat = 0.0
    offset_rad: FiniteFloat = 0.0


class SquareReference(_Strict):
    kind: Literal["square"] = "square"
    amplitude_rad: FiniteFloat = 1.0
    period_s: PositiveFloat = 2.0
    start_s: NonNegativeFloat = 0.0
    offset_rad: FiniteFloat = 0.0


class SineReference(_Strict):
    kind: Literal["sine"] = "sine"
    amplitude_rad: FiniteFloat = 1.0
    period_s: PositiveFloat = 2.0
    start_s: NonNegativeFloat = 0.0
    offset_rad: FiniteFloat = 0.0


class TableReference(_Strict):
    """A recorded or planned reference: one angle per control period from t = 0, relative
    to home, held after the last (`gaintune excite` plans, `gaintune identify` replays
    a log's). The joint starts at rest at the first sample."""

    kind: Literal["table"] = "table"
    position_rad: list[FiniteFloat] = Field(min_length=2, max_length=2_000_000)

    @property
    def offset_rad(self) -> float:
        return self.position_rad[0]


class Waypoint(_Strict):
    """One point of a trajectory: its time from the start and the joint's position,
    relative to home; the velocity and acceleration optional (a JTC goal's point)."""

    time_s: NonNegativeFloat
    position_rad: FiniteFloat
    velocity_rad_s: FiniteFloat | None = None
    acceleration_rad_s2: FiniteFloat | None = None


class TrajectoryReference(_Strict):
    """Waypoints with times, interpolated as joint_trajectory_controller does
    (`sim.trajectory`): linear with positions only, cubic with velocities, quintic with
    velocities and accelerations. The joint starts at rest at the first waypoint's
    position; from the last waypoint's time (the goal) on the reference holds it, and the
    goal settling time is measured in `goal_tolerance_rad` (the JTC's goal tolerance)."""

    kind: Literal["trajectory"] = "trajectory"
    waypoints: list[Waypoint] = Field(min_length=1, max_length=100_000)
    goal_tolerance_rad: PositiveFloat = 0.001

    @property
    def offset_rad(self) -> float:
        return self.waypoints[0].position_rad

    @property
    def goal_time_s(self) -> float:
        return self.waypoints[-1].time_s

    def column(self, field: str) -> list[float] | None:
        """One field of every waypoint, or None where the waypoints do not give it."""
        values = [getattr(w, field) for w in self.waypoints]
        return None if values[0] is None else values

    @model_validator(mode="after")
    def _consistent(self) -> TrajectoryReference:
        times = [w.time_s for w in self.waypoints]
        if any(b <= a for a, b in itertools.pairwise(times)):
            raise ValueError("waypoints: times must increase strictly")
        for field in ("velocity_rad_s", "acceleration_rad_s2"):
            given = {getattr(w, field) is not None for w in self.waypoints}
            if len(given) > 1:
                raise ValueError(f"waypoints: give {field} for every waypoint or for none")
        if self.column("acceleration_rad_s2") and not self.column("velocity_rad_s"):
            raise ValueError("waypoints: accelerations need velocities (a quintic spline)")
        return self


ReferenceSpec = Annotated[
    StepReference | SquareReference | SineReference | TableReference | TrajectoryReference,
    Field(discriminator="kind"),
]


REFERENCE_KINDS = ("step", "square", "sine", "table", "trajectory")
NEVER = 2**63 - 1  # the int64 maximum: a step index no run reaches


class Friction(_Strict):
    """Friction of eq. (27); None takes the paper's identified values for the joint."""

    coulomb_nm: NonNegativeFloat | None = None
    viscous_nm_s: NonNegativeFloat | None = None
    feedforward_fraction: Annotated[float, Field(ge=0.0, le=1.0)] = 0.9


class ExternalDisturbance(_Strict):
    """d1 of eq. (28); defaults are the paper's (peak 15 Nm)."""

    sine_nm: FiniteFloat = 5.0
    triangle_nm: FiniteFloat = 5.0
    offset_nm: FiniteFloat = 5.0
    t0_s: NonNegativeFloat = 1.0
    t1_s: NonNegativeFloat = 1.0


class Payload(_Strict):
    """d2: a point mass at a frame from t_s on, unknown to the controllers."""

    mass_kg: PositiveFloat = 2.0
    t_s: NonNegativeFloat = 2.0
    frame: str = "tool0"


class Noise(_Strict):
    """Band-limited white noise; SNR relative to the reference signal's power (dB)."""

    position_snr_db: FiniteFloat | None = 124.0
    velocity_snr_db: FiniteFloat | None = 74.0
    seed: Annotated[int, Field(ge=0)] = 0


class InitialState(_Strict):
    """Where a run starts, for a log of a robot that was already running (joint mode).

    Without it the joint starts at rest at the reference's level and the controller from
    its own initial state: integrator and observer at zero, nothing in the delay ring, the
    actuator unloaded. With `command_nm`, the controller was applying that command: its
    internal states are set so that it gives that command at the first sample (the PID's
    integrator, the ESO's disturbance estimate), the delay ring holds it and the actuator
    delivers it at its steady state, ringing about it as `ringing_nm` and
    `ringing_quadrature_nm` say (the two-mass drive of eq. (26) rings at 9 kHz for
    seconds after a change of command, and that ringing moves a link held by friction:
    `sim.physics`)."""

    angle_rad: FiniteFloat | None = None  # relative to home; None: the reference's level
    velocity_rad_s: FiniteFloat = 0.0
    command_nm: FiniteFloat | None = None  # None: the controller starts at rest
    # the drive's state x1 less its steady state, and x1' / w (w its resonance), in Nm of
    # command: the ringing's two components at the first sample
    ringing_nm: FiniteFloat = 0.0
    ringing_quadrature_nm: FiniteFloat = 0.0


class MetricsConfig(_Strict):
    rise_limits: tuple[float, float] = (0.0, 0.9)
    settling_band: Annotated[float, Field(gt=0.0, lt=1.0)] = 0.01
    steady_fraction: Annotated[float, Field(gt=0.0, le=1.0)] = 0.25
    steady_after_s: NonNegativeFloat | None = None
    divergence_error_rad: PositiveFloat = 3.0
    divergence_velocity_rad_s: PositiveFloat = 100.0

    @model_validator(mode="after")
    def _ordered_limits(self) -> MetricsConfig:
        lo, hi = self.rise_limits
        if not 0.0 <= lo < hi <= 1.0:
            raise ValueError("rise_limits must satisfy 0 <= low < high <= 1")
        return self


class UrdfRobot(_Strict):
    """A robot described by a URDF file; meshes are not read (dynamics only).

    `sha256`, when given, pins the file's content: a run refuses a file that changed.
    Relative paths in a scenario or study file are relative to that file.
    """

    urdf: str = Field(min_length=1)
    package_dirs: tuple[str, ...] = ()
    # the base is fixed to the world: a manipulator bolted to its table
    root_joint: Literal["fixed"] = "fixed"
    sha256: Annotated[str, Field(pattern="^[0-9a-f]{64}$")] | None = None


# an example-robot-data name (`ur5`) or a URDF
RobotSpec = str | UrdfRobot


def robot_label(robot: RobotSpec) -> str:
    """A short name of a robot for titles and tables."""
    return robot if isinstance(robot, str) else Path(robot.urdf).name


def resolve_robot_paths(data: dict[str, Any], base_dir: Path) -> dict[str, Any]:
    """The fields with a URDF robot's relative paths made relative to `base_dir`."""
    spec = data.get("robot")
    if not isinstance(spec, dict) or not isinstance(spec.get("urdf"), str):
        return data
    dirs = spec.get("package_dirs") or []
    resolved = {
        **spec,
        "urdf": str((base_dir / spec["urdf"]).resolve()),
        "package_dirs": [str((base_dir / d).resolve()) for d in dirs if isinstance(d, str)],
    }
    return {**data, "robot": resolved}


class Scenario(_Strict):
    name: str = "scenario"
    robot: RobotSpec = "ur5"
    joint: str | int = "elbow_joint"
    home: list[FiniteFloat] | None = None
    mode: Literal["joint", "arm"] = "joint"
    # arm mode: the joints that move (default: all; the others are locked at home), a
    # reference per joint (default: `reference` for each), and joints whose controller
    # keeps given gains while the simulated (tuned) gains drive the rest
    joints: list[str] | None = None
    references: dict[str, ReferenceSpec] = Field(default_factory=dict)
    fixed_gains: dict[str, dict[str, FiniteFloat]] = Field(default_factory=dict)
    duration_s: PositiveFloat = 4.0
    control_rate_hz: Annotated[float, Field(gt=0.0, le=100_000.0)] = 1000.0
    physics_substeps: Annotated[int, Field(ge=1, le=100)] = 1
    # whole control periods between computing a torque and the actuator receiving it
    # (computation, bus); the controllers do not know of it and their observers see
    # the torque they commanded
    control_delay_steps: Annotated[int, Field(ge=0, le=100)] = 0
    reference: ReferenceSpec = Field(default_factory=SquareReference)
    actuator: Literal["ideal", "two_mass"] = "two_mass"
    # a scale on the torque the actuator delivers (a torque-constant error): what the
    # gain margins sweep; the controllers do not know of it
    actuator_gain: Annotated[float, Field(gt=0.0, le=1000.0, allow_inf_nan=False)] = 1.0
    torque_limit_nm: PositiveFloat | None = None
    # where the rated torque holds: on the controller's command (the paper's reading) or
    # at the link, through the actuator's DC gain (eq. (26) passes 0.625 of the command)
    torque_limit_at: Literal["command", "link"] = "command"
    # an incremental encoder: the measured angle is a whole number of counts (None: exact)
    encoder_counts_per_rev: Annotated[int, Field(ge=4, le=2**40)] | None = None
    # a gear's backlash between the joint and the encoder the controller reads (joint
    # mode): the reading follows the joint only once the joint has moved through the gap
    backlash_rad: Annotated[float, Field(ge=0.0, le=0.5, allow_inf_nan=False)] = 0.0
    friction: Friction = Field(default_factory=Friction)
    external_disturbance: ExternalDisturbance | None = None
    payload: Payload | None = None
    inertia_mismatch: Annotated[float, Field(gt=0.0, allow_inf_nan=False)] = 1.0
    # the joint's true inertia over the model's D_jj (an unmodelled rotor, a wrong CAD
    # mass): the plant's, not the controllers' (compare inertia_mismatch); in arm mode
    # the excess is the joint's armature, (scale - 1) D_jj at home
    inertia_scale: Annotated[float, Field(gt=0.0, le=100.0, allow_inf_nan=False)] = 1.0
    noise: Noise | None = Field(default_factory=Noise)
    metrics: MetricsConfig = Field(default_factory=MetricsConfig)
    initial_state: InitialState | None = None
    calibration: Calibration | None = None

    @model_validator(mode="after")
    def _arm_fields(self) -> Scenario:
        if self.mode == "joint" and (self.joints or self.references or self.fixed_gains):
            raise ValueError("joints, references and fixed_gains need mode: arm")
        if self.mode == "arm" and self.initial_state is not None:
            raise ValueError("initial_state: only in mode: joint (arm runs start at rest)")
        if self.mode == "arm" and self.backlash_rad > 0.0:
            raise ValueError("backlash_rad: only in mode: joint")
        initial = self.initial_state or InitialState()
        rung = initial.ringing_nm != 0.0 or initial.ringing_quadrature_nm != 0.0
        if rung and (initial.command_nm is None or self.actuator == "ideal"):
            raise ValueError(
                "initial_state.ringing_nm, ringing_quadrature_nm: the ringing of a drive"
                " that holds a command: need command_nm and actuator: two_mass"
            )
        if self.mode == "arm" and self.joints is not None:
            if isinstance(self.joint, str) and self.joint not in self.joints:
                raise ValueError(f"joint: {self.joint!r} must be one of the moving joints")
            for name in [*self.references, *self.fixed_gains]:
                if name not in self.joints:
                    raise ValueError(f"{name!r} is not one of the moving joints")
        return self

    @model_validator(mode="after")
    def _bounded_length(self) -> Scenario:
        steps = self.duration_s * self.control_rate_hz
        if steps > 2_000_000:
            raise ValueError(f"duration_s x control_rate_hz = {steps:.0f} steps, above 2e6")
        if steps < 2:
            raise ValueError("duration_s: the scenario must last at least two control steps")
        return self

    @model_validator(mode="after")
    def _goal_within_the_run(self) -> Scenario:
        for spec in [self.reference, *self.references.values()]:
            if isinstance(spec, TrajectoryReference) and spec.goal_time_s >= self.duration_s:
                raise ValueError(
                    f"reference: the last waypoint (t = {spec.goal_time_s:g} s, the goal) "
                    f"must come before the end of the run, duration_s = {self.duration_s:g}"
                )
        return self

    def replace(self, **changes: Any) -> Scenario:
        """A validated copy with some fields changed (nested fields as mappings)."""
        return scenario_from_mapping({**self.model_dump(), **changes}, self.name)

    @property
    def encoder_step_rad(self) -> float:
        """One encoder count in rad; 0 for an exact measurement."""
        counts = self.encoder_counts_per_rev
        return 0.0 if counts is None else 2.0 * math.pi / counts

    @property
    def step_s(self) -> float:
        return 1.0 / self.control_rate_hz

    @property
    def n_steps(self) -> int:
        return math.floor(self.duration_s * self.control_rate_hz + 1e-9)

    @property
    def payload_physics_step(self) -> int:
        """The first physics sub-step that carries the payload (never, without one)."""
        if self.payload is None:
            return NEVER
        return math.ceil(self.payload.t_s / self.step_s * self.physics_substeps - 1e-9)


def format_validation_error(error: ValidationError, source: str) -> str:
    """One line per problem, naming the dotted field path and the source."""
    lines = []
    for item in error.errors():
        loc = [str(p) for p in item["loc"]]
        # drop the tag that pydantic puts after a discriminated union (reference.sine.x)
        loc = [
            p
            for i, p in enumerate(loc)
            if not (i and loc[i - 1] == "reference" and p in REFERENCE_KINDS)
        ]
        path = ".".join(loc)
        message = item["msg"].removeprefix("Value error, ")
        lines.append(f"{source}: {path or '(root)'}: {message}")
    return "\n".join(lines)


def scenario_from_mapping(data: Any, source: str = "scenario") -> Scenario:
    if not isinstance(data, dict):
        raise ScenarioError(f"{source}: expected a mapping of scenario fields")
    try:
        return Scenario.model_validate(data)
    except ValidationError as e:
        raise ScenarioError(format_validation_error(e, source)) from None


def load_yaml(path: Path) -> Any:
    try:
        return yaml.safe_load(path.read_text())
    except FileNotFoundError:
        raise ScenarioError(f"{path}: no such file") from None
    except yaml.YAMLError as e:
        raise ScenarioError(f"{path}: not valid YAML: {e}") from None


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario YAML file."""
    path = Path(path)
    data = load_yaml(path)
    if isinstance(data, dict):
        data = resolve_robot_paths(data, path.parent)
    return scenario_from_mapping(data, str(path))
