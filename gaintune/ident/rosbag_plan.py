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


def plan_trajectory(plan: Plan, joint: str, home_rad: dict[str, float], store: Typestore) -> Any:
    """The plan of `joint` as a JointTrajectory of every joint in `home_rad` (name:
    home angle, rad), the others held there."""
    types = store.types
    step_s = float(plan.time_s[1] - plan.time_s[0])
    velocity_rad_s = np.gradient(plan.reference_rad, step_s, edge_order=2)
    names = list(home_rad)
    column = names.index(joint)
    points = []
    for k in range(1, plan.time_s.size):
        positions = np.array([home_rad[n] for n in names])
        velocities = np.zeros(len(names))
        positions[column] = plan.reference_rad[k]
        velocities[column] = velocity_rad_s[k]
        points.append(
            types["trajectory_msgs/msg/JointTrajectoryPoint"](
                positions=positions,
                velocities=velocities,
                accelerations=np.zeros(0),
                effort=np.zeros(0),
                time_from_start=_duration(store, round(plan.time_s[k] * NS_PER_S)),
            )
        )
    stamp = types["builtin_interfaces/msg/Time"](sec=0, nanosec=0)
    header = types["std_msgs/msg/Header"](stamp=stamp, frame_id="")
    return types[JOINT_TRAJECTORY](header=header, joint_names=names, points=points)


def write_plan_bag(
    plan: Plan,
    path: str | Path,
    joint: str,
    home_rad: dict[str, float],
    topic: str = JOINT_TRAJECTORY_TOPIC,
) -> None:
    """The plan as a bag folder at `path` (MCAP), one message on `topic`."""
    store = distro_typestore("jazzy")  # trajectory_msgs: the same fields humble to kilted
    message = plan_trajectory(plan, joint, home_rad, store)
    try:
        with Writer(Path(path), version=BAG_VERSION, storage_plugin=StoragePlugin.MCAP) as bag:
            connection = bag.add_connection(topic, JOINT_TRAJECTORY, typestore=store)
            bag.write(connection, 0, store.serialize_cdr(message, JOINT_TRAJECTORY))
    except WriterError as e:
        raise ExcitationError(f"{path}: {e}") from None
