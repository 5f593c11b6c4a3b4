"""The whole-arm logs every reader returns, and their checks: a torque log (`ArmLog`,
the regression's) and a reference log (`ArmReferenceLog`, the output-error fit's)."""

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


@dataclass(frozen=True)
class ArmReferenceLog:
    """Angles and the references the controllers followed, of all joints, sampled every
    `step_s` (the scenario's control period); (N, n_joints) in `joints`' order."""

    source: str
    joints: tuple[str, ...]
    time_s: np.ndarray  # (N,)
    position_rad: np.ndarray  # (N, n)
    reference_rad: np.ndarray  # (N, n)

    @property
    def samples(self) -> int:
        return int(self.time_s.size)

    def head(self, samples: int) -> ArmReferenceLog:
        """The log's first `samples`: the part a fit sees."""
        return ArmReferenceLog(
            self.source,
            self.joints,
            self.time_s[:samples],
            self.position_rad[:samples],
            self.reference_rad[:samples],
        )


def _uniform_time(
    source: str, joints: tuple[str, ...], time_s: np.ndarray, series: dict[str, np.ndarray]
) -> tuple[np.ndarray, float]:
    """(t on the uniform period from 0, the period) once the log is long enough, finite,
    uniformly sampled (to 1 % of the period) and every joint moves."""
    check_length(source, time_s)
    for name, values in series.items():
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
    motion = np.ptp(series["q"], axis=0)
    still = [joints[j] for j in np.flatnonzero(motion < MIN_MOTION_RAD)]
    if still:
        raise LogError(
            f"{source}: no excitation: {', '.join(still)} moves by less than "
            f"{MIN_MOTION_RAD:g} rad; whole-arm identification needs every joint moving"
        )
    return np.arange(time_s.size) * step, step


def checked_arm_log(
    source: str,
    joints: tuple[str, ...],
    time_s: np.ndarray,
    position_rad: np.ndarray,
    effort_nm: np.ndarray,
) -> ArmLog:
    """The torque log on a uniform period from t = 0, once it passes `_uniform_time`."""
    time, _ = _uniform_time(source, joints, time_s, {"q": position_rad, "effort": effort_nm})
    return ArmLog(source, joints, time, position_rad, effort_nm)


def checked_reference_log(
    source: str,
    joints: tuple[str, ...],
    time_s: np.ndarray,
    position_rad: np.ndarray,
    reference_rad: np.ndarray,
    *,
    step_s: float,
) -> ArmReferenceLog:
    """The reference log on the scenario's control period `step_s` from t = 0, once it
    passes `_uniform_time` and its period is `step_s` (to 1 %)."""
    series = {"q": position_rad, "r": reference_rad}
    time, step = _uniform_time(source, joints, time_s, series)
    if abs(step - step_s) > 0.01 * step_s:
        raise LogError(
            f"{source}: t steps by {step:.6g} s, not the scenario's control period "
            f"{step_s:.6g} s (set control_rate_hz, or resample the log)"
        )
    time = np.arange(time_s.size) * step_s
    return ArmReferenceLog(source, joints, time, position_rad, reference_rad)
