"""Robot models (example-robot-data or a user's URDF) and the single-joint plant of the paper.

The paper's own setup moves one joint and holds the others ("the coupling effect of
other joints is reflected in the applied disturbance torque", section 4). For a serial
arm the joint's own inertia D_jj does not depend on its own angle, so it is a constant,
and gravity G_j(q_j) is a function of one angle, tabulated here with pinocchio.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np
import pinocchio as pin

from gaintune.sim.errors import InputError
from gaintune.sim.scenario import RobotSpec, UrdfRobot
from gaintune.sim.urdf import MAX_URDF_BYTES, UrdfError, model_from_urdf, sha256_of

# Paper, section 4: rated torques and identified friction of the six joints, eq. (27).
PAPER_TORQUE_LIMITS_NM = (85.0, 85.0, 30.0, 30.0, 10.0, 10.0)
PAPER_COULOMB_NM = (5.6665, 2.951, 2.7750, 2.9656, 1.4458, 1.5185)
PAPER_VISCOUS_NM_S = (10.4242, 13.1298, 9.6565, 3.5454, 2.4864, 2.0506)

GRAVITY_TABLE_POINTS = 4096


class RobotError(InputError):
    """An unknown robot, joint or frame, or a configuration of the wrong size."""


def available_robots() -> list[str]:
    """Names that `example_robot_data.load` accepts."""
    from example_robot_data.robots_loader import ROBOTS

    return sorted(ROBOTS)


def read_urdf(spec: UrdfRobot) -> bytes:
    """The URDF file's bytes, size-capped and checked against its pinned sha256."""
    path = Path(spec.urdf)
    try:
        size = path.stat().st_size
        if size > MAX_URDF_BYTES:
            raise UrdfError(f"robot.urdf: {path}: {size} bytes, above the URDF size limit")
        data = path.read_bytes()
    except OSError as e:
        raise UrdfError(f"robot.urdf: cannot read {path}: {e.strerror}") from None
    if spec.sha256 is not None and sha256_of(data) != spec.sha256:
        raise UrdfError(f"robot.urdf: {path} changed: its sha256 is not {spec.sha256}")
    return data


def urdf_home(model: pin.Model) -> np.ndarray:
    """Zero angles, moved to the middle of a joint's limits where zero is outside them."""
    q = pin.neutral(model)
    lower, upper = model.lowerPositionLimit, model.upperPositionLimit
    outside = (q < lower) | (q > upper)
    q[outside] = 0.5 * (lower[outside] + upper[outside])
    return np.asarray(q, dtype=float)


def load_model(robot: RobotSpec) -> tuple[pin.Model, np.ndarray]:
    """The pinocchio model of a robot and its reference configuration: example-robot-data's
    q0, or for a URDF zero angles within the joint limits. Cached per process; a URDF by
    its file's identity and modification, so a changed file is read (and checked) again."""
    if isinstance(robot, UrdfRobot):
        try:
            st = Path(robot.urdf).stat()
        except OSError as e:
            raise UrdfError(f"robot.urdf: cannot read {robot.urdf}: {e.strerror}") from None
        return _urdf_robot(robot, st.st_ino, st.st_size, st.st_mtime_ns, st.st_ctime_ns)
    return _example_robot(robot)


@lru_cache(maxsize=16)
def _urdf_robot(
    spec: UrdfRobot, inode: int, size: int, mtime_ns: int, ctime_ns: int
) -> tuple[pin.Model, np.ndarray]:
    model = model_from_urdf(read_urdf(spec), f"robot.urdf: {spec.urdf}")
    return model, urdf_home(model)


@lru_cache(maxsize=8)
def _example_robot(robot: str) -> tuple[pin.Model, np.ndarray]:
    names = available_robots()
    if robot not in names:
        raise RobotError(f"robot: unknown robot {robot!r}; valid robots: {', '.join(names)}")
    import example_robot_data

    wrapper = example_robot_data.load(robot)
    return wrapper.model, np.asarray(wrapper.q0, dtype=float).copy()


def joint_id(model: pin.Model, joint: str | int) -> int:
    """Pinocchio joint id from a joint name or a 0-based index among the actuated joints."""
    if isinstance(joint, int):
        if not 0 <= joint < model.njoints - 1:
            raise RobotError(f"joint: index {joint} out of range 0..{model.njoints - 2}")
        jid = joint + 1
    else:
        if not model.existJointName(joint):
            valid = ", ".join(list(model.names)[1:])
            raise RobotError(f"joint: unknown joint {joint!r}; valid joints: {valid}")
        jid = int(model.getJointId(joint))
    if model.joints[jid].nq != 1 or model.joints[jid].nv != 1:
        raise RobotError(f"joint: {model.names[jid]!r} is not a single-axis joint (nq = nv = 1)")
    return jid


def with_payload(model: pin.Model, mass_kg: float, frame: str) -> pin.Model:
    """A copy of the model with a point mass rigidly attached at a frame."""
    if not model.existFrame(frame):
        raise RobotError(f"payload.frame: unknown frame {frame!r}")
    loaded = model.copy()
    f = loaded.frames[loaded.getFrameId(frame)]
    point_mass = pin.Inertia(mass_kg, f.placement.translation, np.zeros((3, 3)))
    loaded.inertias[f.parentJoint] = loaded.inertias[f.parentJoint] + point_mass
    return loaded


@dataclass(frozen=True)
class JointDynamics:
    """Rigid-body terms of one joint with the others held: D_jj q'' + G_j(q_j) = tau.

    Gravity is tabulated on one period [q_start, q_start + 2 pi) for revolute joints
    (periodic interpolation); C_jj q' vanishes because dD_jj/dq_j = 0 for a serial arm.
    """

    inertia_kgm2: float
    gravity_nm: np.ndarray  # (GRAVITY_TABLE_POINTS,)
    q_start_rad: float
    dq_rad: float

    def gravity(self, q_rad: np.ndarray | float) -> np.ndarray:
        """Interpolated G_j(q_j), the same rule the compiled kernel uses."""
        x = (np.asarray(q_rad, dtype=float) - self.q_start_rad) / self.dq_rad
        i0 = np.floor(x)
        frac = x - i0
        n = self.gravity_nm.size
        i = i0.astype(np.int64) % n
        return (1.0 - frac) * self.gravity_nm[i] + frac * self.gravity_nm[(i + 1) % n]


def joint_dynamics(model: pin.Model, jid: int, home: np.ndarray) -> JointDynamics:
    """D_jj from pin.crba and a gravity table from pin.computeGeneralizedGravity."""
    data = model.createData()
    iq, iv = model.joints[jid].idx_q, model.joints[jid].idx_v
    inertia = float(pin.crba(model, data, home)[iv, iv])
    q_start = float(home[iq]) - np.pi
    dq = 2.0 * np.pi / GRAVITY_TABLE_POINTS
    gravity = np.empty(GRAVITY_TABLE_POINTS)
    q = home.copy()
    for i in range(GRAVITY_TABLE_POINTS):
        q[iq] = q_start + i * dq
        gravity[i] = pin.computeGeneralizedGravity(model, data, q)[iv]
    return JointDynamics(inertia, gravity, q_start, dq)


def cached_joint_dynamics(
    robot: RobotSpec,
    joint: str | int,
    home: tuple[float, ...],
    payload_kg: float,
    payload_frame: str,
) -> JointDynamics:
    """Joint dynamics of a robot, with or without payload. The payload is a point mass,
    so D_jj and G_j are linear in its mass: the terms with it are those without plus
    payload_kg times a unit mass's increment. Two pinocchio tables per robot, joint,
    home and frame, cached per process, serve every mass a fit or a sweep tries (each
    mass's own table cost 6 ms of Python-looped pinocchio calls, 40 % of `identify`)."""
    bare = _unit_mass_dynamics(robot, joint, home, None)
    if payload_kg == 0.0:
        return bare
    unit = _unit_mass_dynamics(robot, joint, home, payload_frame)
    return JointDynamics(
        bare.inertia_kgm2 + payload_kg * (unit.inertia_kgm2 - bare.inertia_kgm2),
        bare.gravity_nm + payload_kg * (unit.gravity_nm - bare.gravity_nm),
        bare.q_start_rad,
        bare.dq_rad,
    )


@lru_cache(maxsize=32)
def _unit_mass_dynamics(
    robot: RobotSpec, joint: str | int, home: tuple[float, ...], frame: str | None
) -> JointDynamics:
    """Joint dynamics of the robot with 1 kg at `frame` (None: no payload), cached."""
    model, _ = load_model(robot)
    jid = joint_id(model, joint)
    if frame is not None:
        model = with_payload(model, 1.0, frame)
    return joint_dynamics(model, jid, np.asarray(home, dtype=float))


def home_configuration(robot: RobotSpec, home: list[float] | None) -> np.ndarray:
    """The scenario's home configuration, or the robot's reference configuration."""
    model, q0 = load_model(robot)
    if home is None:
        return q0
    q = np.asarray(home, dtype=float)
    if q.shape != (model.nq,):
        raise RobotError(f"home: expected {model.nq} joint values for {robot}, got {q.size}")
    return q


def home_angle(robot: RobotSpec, home: list[float] | None, joint: str | int) -> float:
    """One joint's home angle (rad): the scenario's home, or the robot's reference."""
    model, _ = load_model(robot)
    q = home_configuration(robot, home)
    return float(q[model.joints[joint_id(model, joint)].idx_q])


def moving_joint_names(robot: RobotSpec, joints: list[str] | None) -> list[str]:
    """The joints an arm scenario moves: its `joints`, else every joint of the robot."""
    if joints:
        return list(joints)
    model, _ = load_model(robot)
    return [str(model.names[j]) for j in range(1, model.njoints)]


def joint_index(robot: RobotSpec, joint: str | int) -> int:
    """0-based index of the joint among the actuated joints (for per-joint tables)."""
    model, _ = load_model(robot)
    return joint_id(model, joint) - 1


def joint_name(robot: RobotSpec, joint: str | int) -> str:
    model, _ = load_model(robot)
    return str(model.names[joint_id(model, joint)])


def default_torque_limit(robot: RobotSpec, index: int) -> float:
    """The paper's rated torque for example-robot-data's six-joint arms, else the URDF's
    effort limit."""
    model, _ = load_model(robot)
    if model.nv == 6 and isinstance(robot, str):
        return PAPER_TORQUE_LIMITS_NM[index]
    return float(model.effortLimit[model.joints[index + 1].idx_v])


def default_friction(robot: RobotSpec, index: int) -> tuple[float, float]:
    """The paper's identified friction (Coulomb Nm, viscous Nm s/rad) for example-robot-data's
    six-joint arms; a URDF's `<dynamics friction damping>`; else none."""
    model, _ = load_model(robot)
    if model.nv == 6 and isinstance(robot, str):
        return PAPER_COULOMB_NM[index], PAPER_VISCOUS_NM_S[index]
    if isinstance(robot, UrdfRobot):
        iv = model.joints[index + 1].idx_v
        return float(model.friction[iv]), float(model.damping[iv])
    return 0.0, 0.0


@dataclass(frozen=True)
class JointLimits:
    """A joint's limits from its model: angle (rad), speed (rad/s), torque (Nm)."""

    lower_rad: float
    upper_rad: float
    velocity_rad_s: float
    torque_nm: float


def joint_limits(robot: RobotSpec, joint: str | int, torque_limit_nm: float | None) -> JointLimits:
    """The URDF limits of one joint; the torque is the scenario's limit when it sets one."""
    model, _ = load_model(robot)
    jid = joint_id(model, joint)
    iq, iv = model.joints[jid].idx_q, model.joints[jid].idx_v
    torque = default_torque_limit(robot, jid - 1) if torque_limit_nm is None else torque_limit_nm
    return JointLimits(
        float(model.lowerPositionLimit[iq]),
        float(model.upperPositionLimit[iq]),
        float(model.velocityLimit[iv]),
        float(torque),
    )


def joint_drive(
    robot: RobotSpec,
    index: int,
    coulomb_nm: float | None,
    viscous_nm_s: float | None,
    torque_limit_nm: float | None,
) -> tuple[float, float, float]:
    """Coulomb friction (Nm), viscous friction (Nm s/rad) and torque limit (Nm) of one
    joint: the values given, else the robot's defaults."""
    coulomb0, viscous0 = default_friction(robot, index)
    return (
        coulomb0 if coulomb_nm is None else coulomb_nm,
        viscous0 if viscous_nm_s is None else viscous_nm_s,
        torque_limit_nm if torque_limit_nm is not None else default_torque_limit(robot, index),
    )
