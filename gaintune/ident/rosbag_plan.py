"""An excitation plan as a rosbag2 recording the robot replays: one
`trajectory_msgs/msg/JointTrajectory` on the joint trajectory controller's command topic,
so that `ros2 bag play PLAN` runs the plan while `ros2 bag record` logs the run.

Every joint the URDF moves is named (a JTC refuses a goal without all of its joints
unless `allow_partial_joints_goal`), the others held at home. A point every control
period after t = 0 (the plan starts at home, where the joint already is), with the
plan's velocity, so that the JTC interpolates by cubic spline (positions and
velocities) through the plan's own samples. The header stamp is zero: the controller
starts the trajectory when it receives it.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Literal

import numpy as np
from rosbags.rosbag2 import StoragePlugin, Writer, WriterError
from rosbags.typesys.store import Typestore

from gaintune.ident.excitation import ExcitationError, Plan
from gaintune.ident.ros_types import distro_typestore

JOINT_TRAJECTORY = "trajectory_msgs/msg/JointTrajectory"
JOINT_TRAJECTORY_TOPIC = "/joint_trajectory_controller/joint_trajectory"
# metadata version 8 (iron's rosbag2 and later); rosbags writes 8 or 9
BAG_VERSION: Literal[8] = 8
NS_PER_S = 1_000_000_000


def _duration(store: Typestore, ns: int) -> Any:
    return store.types["builtin_interfaces/msg/Duration"](sec=ns // NS_PER_S, nanosec=ns % NS_PER_S)


def trajectory_message(
    store: Typestore,
    names: list[str],
    time_s: np.ndarray,
    position_rad: np.ndarray,
    velocity_rad_s: np.ndarray,
) -> Any:
    """A JointTrajectory of the joints `names` through positions and velocities (N, J)
    on time_s, one point per sample after t = 0 (the robot is at the first one)."""
    types = store.types
    points = [
        types["trajectory_msgs/msg/JointTrajectoryPoint"](
            positions=np.asarray(position_rad[k], dtype=float),
            velocities=np.asarray(velocity_rad_s[k], dtype=float),
            accelerations=np.zeros(0),
            effort=np.zeros(0),
            time_from_start=_duration(store, round(time_s[k] * NS_PER_S)),
        )
        for k in range(1, time_s.size)
    ]
    stamp = types["builtin_interfaces/msg/Time"](sec=0, nanosec=0)
    header = types["std_msgs/msg/Header"](stamp=stamp, frame_id="")
    return types[JOINT_TRAJECTORY](header=header, joint_names=names, points=points)


def plan_trajectory(plan: Plan, joint: str, home_rad: dict[str, float], store: Typestore) -> Any:
    """The plan of `joint` as a JointTrajectory of every joint in `home_rad` (name:
    home angle, rad), the others held there."""
    step_s = float(plan.time_s[1] - plan.time_s[0])
    names = list(home_rad)
    column = names.index(joint)
    position = np.tile([home_rad[n] for n in names], (plan.time_s.size, 1))
    velocity = np.zeros_like(position)
    position[:, column] = plan.reference_rad
    velocity[:, column] = np.gradient(plan.reference_rad, step_s, edge_order=2)
    return trajectory_message(store, names, plan.time_s, position, velocity)


def write_trajectory_bag(
    path: str | Path, message: Any, store: Typestore, topic: str = JOINT_TRAJECTORY_TOPIC
) -> None:
    """One JointTrajectory as a bag folder at `path` (MCAP), on `topic`."""
    try:
        with Writer(Path(path), version=BAG_VERSION, storage_plugin=StoragePlugin.MCAP) as bag:
            connection = bag.add_connection(topic, JOINT_TRAJECTORY, typestore=store)
            bag.write(connection, 0, store.serialize_cdr(message, JOINT_TRAJECTORY))
    except WriterError as e:
        raise ExcitationError(f"{path}: {e}") from None


def write_plan_bag(
    plan: Plan,
    path: str | Path,
    joint: str,
    home_rad: dict[str, float],
    topic: str = JOINT_TRAJECTORY_TOPIC,
) -> None:
    """The plan as a bag folder at `path` (MCAP), one message on `topic`."""
    store = plan_typestore()
    write_trajectory_bag(path, plan_trajectory(plan, joint, home_rad, store), store, topic)


def plan_typestore() -> Typestore:
    return distro_typestore("jazzy")  # trajectory_msgs: the same fields humble to kilted
