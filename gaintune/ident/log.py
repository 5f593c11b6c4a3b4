"""A robot's log for identification: time, the measured angle, and what drove the joint.

CSV with a header naming the columns: `t` (s), `q` (rad, measured) and either `r` (rad,
the reference the robot's controller followed) or `tau` (Nm, the torque applied at the
joint); `t_s`, `q_rad`, `r_rad` and `tau_nm` are accepted too. A rosbag2 recording (a
folder, or its `.db3` or `.mcap` file) is read by `rosbag_log` instead.
Checked before any fit: every value a finite number, time strictly increasing on the
scenario's control period, long enough, and the reference moving.
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from gaintune.ident.log_records import (
    DrivenBy,
    LogError,
    RobotLog,
    TorqueLog,
    check_length,
    fitted_log,
)
from gaintune.ident.rosbag_log import BagTopics, is_bag, read_bag_log

__all__ = ["BagTopics", "LogError", "RobotLog", "TorqueLog", "read_log"]

ALIASES = {
    "t": ("t", "t_s", "time", "time_s"),
    "q": ("q", "q_rad", "position", "position_rad"),
    "r": ("r", "r_rad", "reference", "reference_rad"),
    "tau": ("tau", "tau_nm", "effort", "effort_nm"),
}
PERIOD_TOLERANCE = 0.01  # of the control period, for each step of `t`


def _columns(header: list[str], source: str) -> dict[str, int]:
    names = [h.strip().lower() for h in header]
    found: dict[str, int] = {}
    for key, aliases in ALIASES.items():
        for alias in aliases:
            if alias in names:
                found[key] = names.index(alias)
                break
    for key in ("t", "q"):
        if key not in found:
            raise LogError(f"{source}: no column {key!r} (columns: {', '.join(names)})")
    if "r" not in found and "tau" not in found:
        raise LogError(
            f"{source}: no column 'r' (the reference the controller followed) or 'tau' "
            "(the torque applied at the joint)"
        )
    return found


def _values(rows: list[list[str]], column: int, name: str, source: str) -> np.ndarray:
    out = np.empty(len(rows))
    for i, row in enumerate(rows):
        line = i + 2  # the header is line 1
        try:
            out[i] = float(row[column])
        except (IndexError, ValueError):
            raise LogError(f"{source}: line {line}: column {name!r} is not a number") from None
        if not np.isfinite(out[i]):
            raise LogError(f"{source}: line {line}: column {name!r} is {row[column].strip()}")
    return out


def read_log(
    path: str | Path, step_s: float, topics: BagTopics | None = None
) -> RobotLog | TorqueLog:
    """The log at `path`, checked against the scenario's control period `step_s`: with
    a reference a `RobotLog`, else with a torque a `TorqueLog`. A rosbag2 recording is
    read from the topics and joint of `topics` (default: `BagTopics()`), a CSV file from
    its columns."""
    if is_bag(path):
        return read_bag_log(path, step_s, topics or BagTopics())
    return _read_csv_log(path, step_s)


def csv_rows(path: str | Path) -> list[list[str]]:
    """The rows of a CSV log, comment lines (`#`) and empty ones left out; LogError
    naming the file if it cannot be read as CSV."""
    try:
        with open(path, newline="") as f:
            return [row for row in csv.reader(f) if row and not row[0].startswith("#")]
    except OSError as e:
        raise LogError(f"{path}: cannot read: {e.strerror}") from None
    except (UnicodeDecodeError, csv.Error) as e:
        raise LogError(f"{path}: not a CSV file: {e}") from None


def _read_csv_log(path: str | Path, step_s: float) -> RobotLog | TorqueLog:
    source = str(path)
    rows = csv_rows(path)
    if not rows:
        raise LogError(f"{source}: empty")
    columns = _columns(rows[0], source)
    body = rows[1:]
    driven_by: DrivenBy = "r" if "r" in columns else "tau"
    t, q, r = (_values(body, columns[k], k, source) for k in ("t", "q", driven_by))
    check_length(source, t)
    dt = np.diff(t)
    if np.any(dt <= 0.0):
        line = int(np.flatnonzero(dt <= 0.0)[0]) + 3
        raise LogError(f"{source}: line {line}: time 't' does not increase")
    off = np.abs(dt - step_s) > PERIOD_TOLERANCE * step_s
    if np.any(off):
        line = int(np.flatnonzero(off)[0]) + 3
        raise LogError(
            f"{source}: line {line}: 't' steps by {dt[off][0]:.6g} s, not the scenario's "
            f"control period {step_s:.6g} s (set control_rate_hz, or resample the log)"
        )
    return fitted_log(source, t, q, r, driven_by)
