"""rosbag2 recordings written by the tests with rosbags' own writer, from the project's
logs: a reference log as the joint trajectory controller's state, a torque log as joint
states, a whole arm's torque log as joint states of all its joints. Nothing binary is
committed; every bag is written into the test's tmp_path."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys.store import Typestore

from gaintune.ident.arm.records import ArmLog
from gaintune.ident.log import RobotLog, TorqueLog
from gaintune.ident.ros_types import CONTROLLER_STATE, JOINT_STATE, distro_typestore
from gaintune.ident.rosbag_log import CONTROLLER_STATE_TOPIC, JOINT_STATES_TOPIC

STORAGES = {"sqlite3": StoragePlugin.SQLITE3, "mcap": StoragePlugin.MCAP}
FIRST_STAMP_NS = 1_700_000_000_123_456_789  # a robot's clock: far from zero, not round
OTHER_JOINT = "shoulder"  # a second joint in every message, before the logged one


@dataclass(frozen=True)
class Recording:
    """How the bag is written: the stamps (default: the log's times), the order the
    recorder stored the messages in (default: by stamp), the joint's name."""

    storage: str = "sqlite3"
    joint: str = "elbow"
    stamp_ns: np.ndarray | None = None
    stored_order: np.ndarray | None = None
    topic: str | None = None
    distro: str = "jazzy"
    # humble's legacy ~/state topic: only the deprecated desired and actual filled
    legacy_state: bool = False
    effort: bool = True  # joint states with an effort interface


def stamps_of(log: RobotLog | TorqueLog) -> np.ndarray:
    """The log's times as header stamps (integer ns)."""
    return FIRST_STAMP_NS + np.round(log.time_s * 1e9).astype(np.int64)


def _header(store: Typestore, stamp_ns: int) -> Any:
    types = store.types
    stamp = types["builtin_interfaces/msg/Time"](
        sec=stamp_ns // 1_000_000_000, nanosec=stamp_ns % 1_000_000_000
    )
    return types["std_msgs/msg/Header"](stamp=stamp, frame_id="")


def _point(store: Typestore, positions: Sequence[float]) -> Any:
    types = store.types
    zero = types["builtin_interfaces/msg/Duration"](sec=0, nanosec=0)
    return types["trajectory_msgs/msg/JointTrajectoryPoint"](
        positions=np.array(positions, dtype=float),
        velocities=np.zeros(len(positions)),
        accelerations=np.zeros(0),
        effort=np.zeros(0),
        time_from_start=zero,
    )


def _multi_dof_point(store: Typestore) -> Any:
    zero = store.types["builtin_interfaces/msg/Duration"](sec=0, nanosec=0)
    return store.types["trajectory_msgs/msg/MultiDOFJointTrajectoryPoint"](
        transforms=[], velocities=[], accelerations=[], time_from_start=zero
    )


def controller_state(
    store: Typestore, stamp_ns: int, measured: float, reference: float, how: Recording
) -> Any:
    """A JTC state message of two joints, `how.joint` second (the other at rest at 0)."""
    fields: dict[str, Any] = {
        "header": _header(store, stamp_ns),
        "joint_names": [OTHER_JOINT, how.joint],
        "reference": _point(store, [0.0, reference]),
        "feedback": _point(store, [0.0, measured]),
        "error": _point(store, [0.0, reference - measured]),
        "output": _point(store, [0.0, 0.0]),
        "multi_dof_joint_names": [],
    }
    for name in ("reference", "feedback", "error", "output"):
        fields[f"multi_dof_{name}"] = _multi_dof_point(store)
    cls = store.types[CONTROLLER_STATE]
    if "speed_scaling_factor" in cls.__dataclass_fields__:
        fields["speed_scaling_factor"] = 1.0
    else:  # humble's deprecated copies
        fields |= {"desired": fields["reference"], "actual": fields["feedback"]}
        fields |= {"multi_dof_desired": _multi_dof_point(store)}
        fields |= {"multi_dof_actual": _multi_dof_point(store)}
        if how.legacy_state:
            for name in ("reference", "feedback", "output"):
                fields[name] = _point(store, [])
    return cls(**fields)


def joint_state(
    store: Typestore, stamp_ns: int, position: float, effort: float, how: Recording
) -> Any:
    return store.types[JOINT_STATE](
        header=_header(store, stamp_ns),
        name=[OTHER_JOINT, how.joint],
        position=np.array([0.0, position]),
        velocity=np.zeros(2),
        effort=np.array([0.0, effort]) if how.effort else np.zeros(0),
    )


def write_bag(path: Path, log: RobotLog | TorqueLog, how: Recording = Recording()) -> Path:
    """The log as a bag at `path` (a folder): a RobotLog on the controller state topic,
    a TorqueLog on the joint states topic."""
    store = distro_typestore(how.distro)
    stamp_ns = stamps_of(log) if how.stamp_ns is None else how.stamp_ns
    order = np.arange(stamp_ns.size) if how.stored_order is None else how.stored_order
    if isinstance(log, RobotLog):
        msgtype, topic, driver = CONTROLLER_STATE, CONTROLLER_STATE_TOPIC, log.reference_rad
        make = controller_state
    else:
        msgtype, topic, driver = JOINT_STATE, JOINT_STATES_TOPIC, log.torque_nm
        make = joint_state
    with Writer(path, version=9, storage_plugin=STORAGES[how.storage]) as writer:
        connection = writer.add_connection(how.topic or topic, msgtype, typestore=store)
        for arrival, i in enumerate(order):
            message = make(
                store, int(stamp_ns[i]), float(log.position_rad[i]), float(driver[i]), how
            )
            # the recorder's receive time: in storage order, 0.3 ms after the first stamp
            received_ns = int(stamp_ns[0]) + 300_000 + arrival * 1_000_000
            writer.write(connection, received_ns, store.serialize_cdr(message, msgtype))
    return path


def write_arm_bag(path: Path, log: ArmLog, distro: str = "jazzy") -> Path:
    """A whole arm's log as sensor_msgs/JointState messages of all its joints (position
    and effort; the velocity zero, as identify --arm estimates it from the angle), in
    the reverse of the log's joint order: joints are mapped by name, not by order."""
    store = distro_typestore(distro)
    with Writer(path, version=9, storage_plugin=StoragePlugin.SQLITE3) as writer:
        connection = writer.add_connection(JOINT_STATES_TOPIC, JOINT_STATE, typestore=store)
        for k in range(log.samples):
            stamp_ns = FIRST_STAMP_NS + round(log.time_s[k] * 1e9)
            message = store.types[JOINT_STATE](
                header=_header(store, stamp_ns),
                name=list(reversed(log.joints)),
                position=log.position_rad[k][::-1].copy(),
                velocity=np.zeros(len(log.joints)),
                effort=log.effort_nm[k][::-1].copy(),
            )
            writer.write(connection, stamp_ns + 300_000, store.serialize_cdr(message, JOINT_STATE))
    return path


def write_arm_reference_bag(
    path: Path,
    joints: Sequence[str],
    time_s: np.ndarray,
    position_rad: np.ndarray,
    reference_rad: np.ndarray,
) -> Path:
    """A whole arm's reference log as the joint trajectory controller's state of all its
    joints (jazzy's, reference and feedback positions), in the reverse of the log's joint
    order: joints are mapped by name."""
    store = distro_typestore("jazzy")
    names = list(reversed(joints))
    with Writer(path, version=9, storage_plugin=StoragePlugin.SQLITE3) as writer:
        connection = writer.add_connection(
            CONTROLLER_STATE_TOPIC, CONTROLLER_STATE, typestore=store
        )
        for k in range(time_s.size):
            stamp_ns = FIRST_STAMP_NS + round(time_s[k] * 1e9)
            measured, reference = position_rad[k][::-1], reference_rad[k][::-1]
            fields: dict[str, Any] = {
                "header": _header(store, stamp_ns),
                "joint_names": names,
                "reference": _point(store, reference),
                "feedback": _point(store, measured),
                "error": _point(store, reference - measured),
                "output": _point(store, np.zeros(len(names))),
                "multi_dof_joint_names": [],
                "speed_scaling_factor": 1.0,
            }
            for name in ("reference", "feedback", "error", "output"):
                fields[f"multi_dof_{name}"] = _multi_dof_point(store)
            message = store.serialize_cdr(store.types[CONTROLLER_STATE](**fields), CONTROLLER_STATE)
            writer.write(connection, stamp_ns + 300_000, message)
    return path
