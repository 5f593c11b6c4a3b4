"""A rosbag2 recording (a folder with metadata.yaml, or one `.db3` or `.mcap` file) as a
joint's log, read with `rosbags` (pure Python, no ROS install).

- A reference log (`RobotLog`) from the joint trajectory controller's state
  (`control_msgs/msg/JointTrajectoryControllerState`): `reference.positions` is what the
  controller followed, `feedback.positions` the measured angle (humble's JTC also fills
  the deprecated `desired` and `actual`, read when `reference` is empty).
- A torque log (`TorqueLog`) from `sensor_msgs/msg/JointState`: `position` and `effort`.

The joint is found by its name in each message (`joint_names`, `name`): the URDF's.
Samples are placed at their header stamps, not at the time the recorder received them,
sorted, and linearly interpolated onto the scenario's control period from the first
stamp: jitter, a dropped message or a recording at another rate are resampled as long
as no two stamps are more than `max_gap_periods` control periods apart; a wider gap is
refused with one line naming the topic and the time.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from rosbags.interfaces import Connection
from rosbags.rosbag2 import Reader
from rosbags.rosbag2.errors import ReaderError
from rosbags.serde import SerdeError

from gaintune.ident.log_records import (
    DrivenBy,
    LogError,
    RobotLog,
    TorqueLog,
    check_length,
    fitted_log,
)
from gaintune.ident.ros_types import CONTROLLER_STATE, JOINT_STATE, typestore_for

BAG_SUFFIXES = (".db3", ".mcap")
CONTROLLER_STATE_TOPIC = "/joint_trajectory_controller/controller_state"
JOINT_STATES_TOPIC = "/joint_states"
# the widest gap between two stamps interpolated over, in control periods: a message
# dropped at the controller's rate (two periods) with a quarter period of jitter each side
MAX_GAP_PERIODS = 2.5
NS_PER_S = 1_000_000_000


@dataclass(frozen=True)
class BagTopics:
    """Where a joint's log is in a bag.

    A topic left None is looked for under its default name (the controller state first:
    a reference log; then the joint states: a torque log); a topic given must be in the
    bag. `joint` None takes the only joint the messages name."""

    joint: str | None = None
    controller_state: str | None = None
    joint_states: str | None = None
    max_gap_periods: float = MAX_GAP_PERIODS


@dataclass(frozen=True)
class JointSeries:
    """One joint's samples on one topic, in the order of their header stamps."""

    topic: str
    stamp_ns: np.ndarray  # int64, ns since the epoch
    position_rad: np.ndarray  # measured
    driver: np.ndarray  # the reference (rad) or the effort (Nm)
    driven_by: DrivenBy

    def time_s(self) -> np.ndarray:
        """Seconds since the first stamp."""
        return (self.stamp_ns - self.stamp_ns[0]) / NS_PER_S


def is_bag(path: str | Path) -> bool:
    """A rosbag2 folder or storage file (anything else is read as CSV)."""
    path = Path(path)
    return path.is_dir() or path.suffix in BAG_SUFFIXES


def read_bag_log(path: str | Path, step_s: float, topics: BagTopics) -> RobotLog | TorqueLog:
    """The joint's log in the bag at `path`, on the control period `step_s`: a
    `RobotLog` from the controller state, else a `TorqueLog` from the joint states."""
    source = str(path)
    series = read_joint_series(path, topics)
    time_s, position_rad, driver = on_control_period(series, step_s, topics.max_gap_periods, source)
    check_length(source, time_s)
    return fitted_log(source, time_s, position_rad, driver, series.driven_by)


def read_bag_recording(
    path: str | Path, topics: BagTopics
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(t s from the first stamp, the reference, the measured angle) of the joint in the
    controller state: a recorded response for `gaintune metrics`, at its own stamps."""
    source = str(path)
    wanted = BagTopics(topics.joint, topics.controller_state or CONTROLLER_STATE_TOPIC)
    series = read_joint_series(path, wanted)
    if series.stamp_ns.size < 2:
        raise LogError(f"{source}: {series.topic}: {series.stamp_ns.size} message(s) of the joint")
    duplicated = np.flatnonzero(np.diff(series.stamp_ns) == 0)
    if duplicated.size:
        raise LogError(
            f"{source}: {series.topic}: two messages stamped {_stamp(series, int(duplicated[0]))}"
        )
    return series.time_s(), series.driver, series.position_rad


def _decoded(path: str | Path, topics: BagTopics) -> tuple[Any, list[Any]]:
    """(the connection `topics` chooses, its decoded messages in the bag's order)."""
    source = str(path)
    try:
        with Reader(Path(path)) as reader:
            connection = _chosen_connection(reader, topics, source)
            store = typestore_for(connection, reader.ros_distro, source)
            rows = [
                store.deserialize_cdr(raw, connection.msgtype)
                for _, _, raw in reader.messages(connections=[connection])
            ]
    except (ReaderError, FileNotFoundError, PermissionError) as e:
        raise LogError(f"{source}: not a rosbag2 recording: {e}") from None
    except SerdeError as e:
        raise LogError(f"{source}: {connection.topic}: a message does not decode: {e}") from None
    return connection, rows


def read_joint_series(path: str | Path, topics: BagTopics) -> JointSeries:
    """The joint's samples on the topic `topics` chooses, sorted by header stamp."""
    connection, rows = _decoded(path, topics)
    where = f"{path}: {connection.topic}"
    if connection.msgtype == CONTROLLER_STATE:
        return _series(connection.topic, _controller_samples(rows, topics.joint, where), "r")
    return _series(connection.topic, _joint_state_samples(rows, topics.joint, where), "tau")


def joint_state_messages(path: str | Path, topic: str | None) -> tuple[str, list[Any]]:
    """(the topic, its decoded `sensor_msgs/JointState` messages) of the bag at `path`:
    `topic`, or the default joint states topic; for a whole arm's log."""
    connection, rows = _decoded(path, BagTopics(joint_states=topic or JOINT_STATES_TOPIC))
    return connection.topic, rows


def joint_state_series(topic: str, rows: list[Any], joint: str, where: str) -> JointSeries:
    """One joint's (stamp, position, effort) of the joint state messages, by stamp."""
    return _series(topic, _joint_state_samples(rows, joint, where), "tau")


def _topic_list(reader: Reader) -> str:
    return ", ".join(f"{c.topic} ({c.msgtype})" for c in reader.connections) or "no topics"


def _chosen_connection(reader: Reader, topics: BagTopics, source: str) -> Connection:
    """The connection of the topic to read: the one given, else the first default the
    bag has; it must carry the type its role reads."""
    by_topic = {c.topic: c for c in reader.connections}
    if topics.controller_state and topics.joint_states:
        raise LogError(
            f"{source}: give --controller-state-topic (a reference log) or "
            "--joint-states-topic (a torque log), not both"
        )
    if topics.controller_state:
        wanted = [(topics.controller_state, CONTROLLER_STATE)]
    elif topics.joint_states:
        wanted = [(topics.joint_states, JOINT_STATE)]
    else:
        wanted = [(CONTROLLER_STATE_TOPIC, CONTROLLER_STATE), (JOINT_STATES_TOPIC, JOINT_STATE)]
    found = [(t, msgtype) for t, msgtype in wanted if t in by_topic]
    if not found:
        names = " or ".join(f"{t} ({msgtype})" for t, msgtype in wanted)
        raise LogError(f"{source}: no topic {names}; the bag has: {_topic_list(reader)}")
    topic, msgtype = found[0]
    connection = by_topic[topic]
    if connection.msgtype != msgtype:
        raise LogError(f"{source}: {topic} holds {connection.msgtype}, not {msgtype}")
    return connection


def _stamp_ns(message: Any) -> int:
    stamp = message.header.stamp
    return int(stamp.sec) * NS_PER_S + int(stamp.nanosec)


def _joint_index(names: list[str], joint: str | None, what: str) -> int:
    """The index of `joint` among `names` (None: the only one)."""
    if joint is None:
        if len(names) != 1:
            raise LogError(f"{what} names {len(names)} joints ({', '.join(names)}); give --joint")
        return 0
    if joint not in names:
        raise LogError(f"{what} has no joint {joint!r} (it has: {', '.join(names) or 'none'})")
    return names.index(joint)


Sample = tuple[int, float, float]  # (stamp ns, measured angle rad, reference rad or Nm)


def _controller_samples(rows: list[Any], joint: str | None, where: str) -> Iterator[Sample]:
    """(stamp, feedback, reference) of the joint in each controller state."""
    for message in rows:
        what = f"{where} at stamp {_seconds(_stamp_ns(message))}"
        j = _joint_index(list(message.joint_names), joint, what)
        reference, feedback = message.reference, message.feedback
        if not len(reference.positions) and hasattr(message, "desired"):
            reference, feedback = message.desired, message.actual  # humble's JTC
        if len(reference.positions) <= j or len(feedback.positions) <= j:
            raise LogError(f"{what}: no reference or feedback position for joint {j}")
        yield _stamp_ns(message), float(feedback.positions[j]), float(reference.positions[j])


def _joint_state_samples(rows: list[Any], joint: str | None, where: str) -> Iterator[Sample]:
    """(stamp, position, effort) of the joint in each joint state."""
    for message in rows:
        what = f"{where} at stamp {_seconds(_stamp_ns(message))}"
        j = _joint_index(list(message.name), joint, what)
        if len(message.position) <= j or len(message.effort) <= j:
            raise LogError(f"{what}: no position or effort for {message.name[j]!r}")
        yield _stamp_ns(message), float(message.position[j]), float(message.effort[j])


def _series(topic: str, samples: Iterator[Sample], driven_by: DrivenBy) -> JointSeries:
    """The samples sorted by stamp (a recorder may store them out of order)."""
    table = list(samples)
    stamp_ns = np.array([s[0] for s in table], dtype=np.int64)
    values = np.array([s[1:] for s in table], dtype=float).reshape(-1, 2)
    order = np.argsort(stamp_ns, kind="stable")
    return JointSeries(topic, stamp_ns[order], values[order, 0], values[order, 1], driven_by)


def _seconds(stamp_ns: int) -> str:
    """A header stamp in seconds, every nanosecond shown (a float would round it)."""
    return f"{stamp_ns // NS_PER_S}.{stamp_ns % NS_PER_S:09d} s"


def _stamp(series: JointSeries, index: int) -> str:
    """A sample's time: from the first stamp, and its header stamp."""
    ns = int(series.stamp_ns[index])
    offset_s = (ns - int(series.stamp_ns[0])) / NS_PER_S
    return f"t = {offset_s:.6f} s (stamp {_seconds(ns)})"


def _without_repeats(series: JointSeries, source: str) -> JointSeries:
    """The series with a message recorded twice (same stamp, same values) kept once;
    two different samples at one stamp are refused."""
    same_stamp = np.flatnonzero(np.diff(series.stamp_ns) == 0)
    for i in map(int, same_stamp):
        a = (series.position_rad[i], series.driver[i])
        b = (series.position_rad[i + 1], series.driver[i + 1])
        if a != b:
            raise LogError(
                f"{source}: {series.topic}: two different samples stamped {_stamp(series, i)}"
            )
    keep = np.ones(series.stamp_ns.size, dtype=bool)
    keep[same_stamp + 1] = False
    return JointSeries(
        series.topic,
        series.stamp_ns[keep],
        series.position_rad[keep],
        series.driver[keep],
        series.driven_by,
    )


def on_control_period(
    series: JointSeries, step_s: float, max_gap_periods: float, source: str
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(t, measured, driver) every `step_s` from the first stamp to the last, linearly
    interpolated between the stamps that bracket each instant. A stamp on the period
    gives its own sample exactly (the interpolation runs in integer nanoseconds)."""
    series = _without_repeats(series, source)
    if series.stamp_ns.size < 2:
        raise LogError(f"{source}: {series.topic}: {series.stamp_ns.size} message(s) of the joint")
    gap_ns = np.diff(series.stamp_ns)
    limit_ns = max_gap_periods * step_s * NS_PER_S
    wide = np.flatnonzero(gap_ns > limit_ns)
    if wide.size:
        i = int(wide[0])
        raise LogError(
            f"{source}: {series.topic}: no message for {gap_ns[i] / 1e6:.6g} ms after "
            f"{_stamp(series, i)}; the tolerance is {max_gap_periods:g} control periods "
            f"({limit_ns / 1e6:.6g} ms): record at the controller's rate "
            "(or raise --max-gap-periods)"
        )
    elapsed_ns = (series.stamp_ns - series.stamp_ns[0]).astype(float)
    steps = int(np.floor(elapsed_ns[-1] / (step_s * NS_PER_S) + 1e-9)) + 1
    grid_ns = np.round(np.arange(steps) * step_s * NS_PER_S)
    return (
        np.arange(steps) * step_s,
        np.interp(grid_ns, elapsed_ns, series.position_rad),
        np.interp(grid_ns, elapsed_ns, series.driver),
    )
