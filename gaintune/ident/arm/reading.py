"""A whole arm's torque or reference log from a CSV file or a rosbag2 recording.

CSV: a header, then one row per sample. `t` (s) and, for every moving joint of the URDF
by its name, `<joint>.q` (rad, measured) and `<joint>.effort` (Nm, applied) or, for a
reference log, `<joint>.r` (rad, the reference its controller followed); a
`<joint>.v` column (rad/s) may be there and is not read (the velocity is estimated
from q, as the acceleration must be). Lines starting with `#` are comments. The period
must be uniform to 1 %.

rosbag2: the `sensor_msgs/msg/JointState` messages of the joint states topic, each
joint found by its name in every message; the series are placed at their header stamps,
resampled onto the median period from the first stamp (`rosbag_log.on_control_period`:
a gap wider than `max_gap_periods` periods is refused naming the topic and the time);
a reference log from the trajectory controller's state, on the scenario's period.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from gaintune.ident.arm.records import (
    ArmLog,
    ArmReferenceLog,
    checked_arm_log,
    checked_reference_log,
)
from gaintune.ident.log import csv_rows
from gaintune.ident.log_records import LogError
from gaintune.ident.rosbag_log import (
    CONTROLLER_STATE_TOPIC,
    MAX_GAP_PERIODS,
    NS_PER_S,
    BagTopics,
    is_bag,
    joint_state_messages,
    joint_state_series,
    on_control_period,
    read_joint_series,
)


def read_arm_log(
    path: str | Path,
    joints: tuple[str, ...],
    topic: str | None = None,
    max_gap_periods: float = MAX_GAP_PERIODS,
) -> ArmLog:
    """The log of `joints` (the URDF's moving joints, in pinocchio's order) at `path`."""
    if is_bag(path):
        return _read_bag(path, joints, topic, max_gap_periods)
    return checked_arm_log(str(path), joints, *_read_csv(path, joints, "effort"))


def read_arm_reference_log(
    path: str | Path,
    joints: tuple[str, ...],
    step_s: float,
    topic: str | None = None,
    max_gap_periods: float = MAX_GAP_PERIODS,
) -> ArmReferenceLog:
    """The reference log of the moving `joints` at `path` on the control period `step_s`:
    a CSV's `<joint>.q` and `<joint>.r`, or a bag's controller state (`reference` and
    `feedback` positions; `topic`, default `CONTROLLER_STATE_TOPIC`)."""
    source = str(path)
    if not is_bag(path):
        return checked_reference_log(source, joints, *_read_csv(path, joints, "r"), step_s=step_s)
    sampled = []
    for joint in joints:
        series = read_joint_series(
            path, BagTopics(joint, topic or CONTROLLER_STATE_TOPIC, None, max_gap_periods)
        )
        sampled.append(on_control_period(series, step_s, max_gap_periods, source))
    length = min(t.size for t, _, _ in sampled)
    position = np.column_stack([q[:length] for _, q, _ in sampled])
    reference = np.column_stack([r[:length] for _, _, r in sampled])
    time_s = sampled[0][0][:length]
    return checked_reference_log(source, joints, time_s, position, reference, step_s=step_s)


CSV_DRIVERS = {
    "effort": "a whole-arm torque log has t and, per URDF joint, <joint>.q and "
    "<joint>.effort; a log of <joint>.r, the references followed, is fitted with "
    "--arm LOG --scenario ARM_SCENARIO",
    "r": "a whole-arm reference log has t and, per moving joint, <joint>.q and <joint>.r "
    "(the reference its controller followed); a torque log, <joint>.effort, is fitted "
    "with --arm LOG --robot URDF",
}


def _read_csv(
    path: str | Path, joints: tuple[str, ...], driver: str
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(t, q (N, n), the driver's columns (N, n)) of a CSV log; `driver` is the
    columns' suffix, `effort` or `r`."""
    source = str(path)
    rows = csv_rows(path)
    if len(rows) < 2:
        raise LogError(f"{source}: no samples")
    header = [h.strip() for h in rows[0]]
    wanted = ["t"] + [f"{j}.{kind}" for j in joints for kind in ("q", driver)]
    missing = [name for name in wanted if name not in header]
    if missing:
        raise LogError(
            f"{source}: no column {missing[0]!r} ({CSV_DRIVERS[driver]}; columns: "
            f"{', '.join(header)})"
        )
    try:
        table = np.array([[float(row[header.index(n)]) for n in wanted] for row in rows[1:]])
    except (IndexError, ValueError):
        line = next(
            i for i, row in enumerate(rows[1:], start=2) if not _numeric(row, header, wanted)
        )
        raise LogError(f"{source}: line {line}: a column is missing or not a number") from None
    n = len(joints)
    return table[:, 0], table[:, 1 : 2 * n + 1 : 2], table[:, 2 : 2 * n + 1 : 2]


def _numeric(row: list[str], header: list[str], wanted: list[str]) -> bool:
    try:
        [float(row[header.index(n)]) for n in wanted]
    except (IndexError, ValueError):
        return False
    return True


def _read_bag(
    path: str | Path, joints: tuple[str, ...], topic: str | None, max_gap_periods: float
) -> ArmLog:
    source = str(path)
    name, rows = joint_state_messages(path, topic)
    where = f"{source}: {name}"
    series = [joint_state_series(name, rows, joint, where) for joint in joints]
    if series[0].stamp_ns.size < 2:
        raise LogError(f"{where}: {series[0].stamp_ns.size} message(s)")
    step_ns = float(np.median(np.diff(np.unique(series[0].stamp_ns))))
    step_s = round(step_ns) / NS_PER_S
    sampled = [on_control_period(s, step_s, max_gap_periods, source) for s in series]
    length = min(t.size for t, _, _ in sampled)
    time_s = sampled[0][0][:length]
    position = np.column_stack([q[:length] for _, q, _ in sampled])
    effort = np.column_stack([e[:length] for _, _, e in sampled])
    return checked_arm_log(source, joints, time_s, position, effort)
