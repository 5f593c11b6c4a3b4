"""A robot's log for identification: time, the measured angle, and what drove the joint.

CSV with a header naming the columns: `t` (s), `q` (rad, measured) and `r` (rad, the
reference the robot's controller followed); `t_s`, `q_rad` and `r_rad` are accepted too.
Checked before any fit: every value a finite number, time strictly increasing on the
scenario's control period, long enough, and the reference moving.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from sim.errors import InputError

ALIASES = {
    "t": ("t", "t_s", "time", "time_s"),
    "q": ("q", "q_rad", "position", "position_rad"),
    "r": ("r", "r_rad", "reference", "reference_rad"),
    "tau": ("tau", "tau_nm", "effort", "effort_nm"),
}
MIN_SAMPLES = 200
MIN_DURATION_S = 0.5
MIN_EXCITATION_RAD = 1e-3  # the reference's peak-to-peak: below it, nothing to learn
PERIOD_TOLERANCE = 0.01  # of the control period, for each step of `t`


class LogError(InputError):
    """A log that cannot be fitted; the message names the column and the row."""


@dataclass(frozen=True)
class RobotLog:
    path: str
    time_s: np.ndarray
    position_rad: np.ndarray
    reference_rad: np.ndarray

    @property
    def samples(self) -> int:
        return int(self.time_s.size)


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
    if "r" not in found:
        if "tau" in found:
            raise LogError(
                f"{source}: a torque log (column 'tau') is not fitted yet; record the "
                "reference 'r' your controller followed (gaintune excite writes one)"
            )
        raise LogError(f"{source}: no column 'r' (the reference the controller followed)")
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


def read_log(path: str | Path, step_s: float) -> RobotLog:
    """The log at `path`, checked against the scenario's control period `step_s`."""
    source = str(path)
    try:
        with open(path, newline="") as f:
            rows = [row for row in csv.reader(f) if row and not row[0].startswith("#")]
    except OSError as e:
        raise LogError(f"{source}: cannot read: {e.strerror}") from None
    except (UnicodeDecodeError, csv.Error) as e:
        raise LogError(f"{source}: not a CSV file: {e}") from None
    if not rows:
        raise LogError(f"{source}: empty")
    columns = _columns(rows[0], source)
    body = rows[1:]
    t, q, r = (_values(body, columns[k], k, source) for k in ("t", "q", "r"))
    if t.size < MIN_SAMPLES or t[-1] - t[0] < MIN_DURATION_S:
        raise LogError(
            f"{source}: too short: {t.size} samples over {t[-1] - t[0] if t.size else 0:.3g} s; "
            f"a fit needs at least {MIN_SAMPLES} samples and {MIN_DURATION_S} s"
        )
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
    if np.ptp(r) < MIN_EXCITATION_RAD:
        raise LogError(
            f"{source}: no excitation: the reference moves by {np.ptp(r):.3g} rad; run an "
            "excitation plan (gaintune excite) and record that"
        )
    return RobotLog(source, t - t[0], q, r)
