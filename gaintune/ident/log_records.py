"""The logs a fit reads, whatever file they came from: `RobotLog` (the reference the
robot's controller followed) and `TorqueLog` (the torque applied at the joint), the error
for a log that cannot be fitted, and the checks every log passes before a fit.

Below both readers (`log` for CSV, `rosbag_log` for rosbag2), so that neither imports
the other.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from gaintune.sim.errors import InputError

MIN_SAMPLES = 200
MIN_DURATION_S = 0.5
MIN_EXCITATION_RAD = 1e-3  # the reference's peak-to-peak: below it, nothing to learn

DrivenBy = Literal["r", "tau"]


class LogError(InputError):
    """A log that cannot be fitted; the message names the column and the row (or the
    topic and the time)."""


@dataclass(frozen=True)
class RobotLog:
    path: str
    time_s: np.ndarray
    position_rad: np.ndarray
    reference_rad: np.ndarray

    @property
    def samples(self) -> int:
        return int(self.time_s.size)


@dataclass(frozen=True)
class TorqueLog:
    """A log of the torque applied at the joint and the angle it produced."""

    path: str
    time_s: np.ndarray
    position_rad: np.ndarray
    torque_nm: np.ndarray

    @property
    def samples(self) -> int:
        return int(self.time_s.size)


def check_length(source: str, time_s: np.ndarray) -> None:
    """Refuse a log too short to fit: fewer than MIN_SAMPLES or MIN_DURATION_S."""
    span_s = time_s[-1] - time_s[0] if time_s.size else 0.0
    if time_s.size < MIN_SAMPLES or span_s < MIN_DURATION_S:
        raise LogError(
            f"{source}: too short: {time_s.size} samples over {span_s:.3g} s; "
            f"a fit needs at least {MIN_SAMPLES} samples and {MIN_DURATION_S} s"
        )


def fitted_log(
    source: str,
    time_s: np.ndarray,
    position_rad: np.ndarray,
    driver: np.ndarray,
    driven_by: DrivenBy,
) -> RobotLog | TorqueLog:
    """The log of a joint on the control period from t = 0, once it is known to move:
    driven by its reference `r` (rad) a `RobotLog`, by its torque `tau` (Nm) a
    `TorqueLog`."""
    moved = np.ptp(driver) if driven_by == "r" else np.ptp(position_rad)
    if moved < MIN_EXCITATION_RAD:
        what = "the reference" if driven_by == "r" else "the joint"
        raise LogError(
            f"{source}: no excitation: {what} moves by {moved:.3g} rad; run an "
            "excitation plan (gaintune excite) and record that"
        )
    if driven_by == "tau":
        return TorqueLog(source, time_s - time_s[0], position_rad, driver)
    return RobotLog(source, time_s - time_s[0], position_rad, driver)
