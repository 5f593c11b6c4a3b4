"""The whole-arm torque log every reader returns, and its checks."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gaintune.ident.log_records import LogError, check_length

MIN_MOTION_RAD = 1e-3  # a joint's peak-to-peak angle below this: it was not excited


@dataclass(frozen=True)
class ArmLog:
    """Angles and applied torques of all joints, sampled every `step_s`.

    position_rad and effort_nm are (N, n_joints), columns in `joints`' order (the URDF's
    moving joints in pinocchio's order); the time starts at 0."""

    source: str
    joints: tuple[str, ...]
    time_s: np.ndarray  # (N,)
    position_rad: np.ndarray  # (N, n)
    effort_nm: np.ndarray  # (N, n)

    @property
    def samples(self) -> int:
        return int(self.time_s.size)

    @property
    def step_s(self) -> float:
        return float(self.time_s[1] - self.time_s[0])

    def part(self, start: int, stop: int) -> ArmLog:
        """Samples [start, stop), the time kept (not restarted at 0)."""
        return ArmLog(
            self.source,
            self.joints,
            self.time_s[start:stop],
            self.position_rad[start:stop],
            self.effort_nm[start:stop],
        )


def checked_arm_log(
    source: str,
    joints: tuple[str, ...],
    time_s: np.ndarray,
    position_rad: np.ndarray,
    effort_nm: np.ndarray,
) -> ArmLog:
    """The log on a uniform period from t = 0, once it is long enough, finite, uniformly
    sampled (to 1 % of the period) and every joint moves."""
    check_length(source, time_s)
    for name, values in (("q", position_rad), ("effort", effort_nm)):
        bad = np.argwhere(~np.isfinite(values))
        if bad.size:
            row, column = (int(i) for i in bad[0])
            raise LogError(f"{source}: {name} of {joints[column]}: not a number at row {row}")
    period = np.diff(time_s)
    step = float(np.median(period))
    if not step > 0.0 or np.max(np.abs(period - step)) > 0.01 * step:
        row = int(np.argmax(np.abs(period - step)))
        raise LogError(
            f"{source}: t: not uniformly sampled (period {step:.6g} s, row {row + 1} "
            f"after {period[row]:.6g} s); resample the log onto a fixed period"
        )
    motion = np.ptp(position_rad, axis=0)
    still = [joints[j] for j in np.flatnonzero(motion < MIN_MOTION_RAD)]
    if still:
        raise LogError(
            f"{source}: no excitation: {', '.join(still)} moves by less than "
            f"{MIN_MOTION_RAD:g} rad; whole-arm identification needs every joint moving"
        )
    return ArmLog(source, joints, np.arange(time_s.size) * step, position_rad, effort_nm)
