"""The tuning objective: J = w_r t_r + w_o M_p + w_e e_ss per scenario, each term normalised.

Optional terms: settling time, the fraction of time at the torque limit, and chattering
(total variation of the torque command per second), all off by default. A trajectory
reference (`sim.tracking`) adds its path's RMS error and its goal settling time, in
place of the rise time and overshoot it has not.

The paper's "balanced performance on response rapidity and steady-state error while keeping
the system stable" (section 4.2). A failed run (diverged, NaN, left the error band) scores
FAILURE_PENALTY * (2 - t_fail / duration): larger than any run that did not fail, and a
later failure ranks better than an earlier one, so the optimiser still sees a slope.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gaintune.sim.errors import InputError

FAILURE_PENALTY = 1e6


@dataclass(frozen=True, kw_only=True)
class ObjectiveWeights:
    """Weights of the normalised terms; each metric is divided by its scale first."""

    rise_time: float = 1.0
    overshoot: float = 1.0
    steady_state_error: float = 1.0
    settling_time: float = 0.0
    saturation: float = 0.0
    chattering: float = 0.0
    rise_time_scale_s: float = 0.1
    overshoot_scale_pct: float = 1.0
    steady_state_error_scale_deg: float = 0.01
    settling_time_scale_s: float = 0.1
    chattering_scale_nm_per_s: float = 1000.0
    path_error: float = 1.0  # a trajectory's RMS error along its path
    goal_settling: float = 1.0  # a trajectory's settling at its goal
    path_error_scale_deg: float = 0.1
    goal_settling_scale_s: float = 0.1

    def __post_init__(self) -> None:
        for name, value in self.__dict__.items():
            if not np.isfinite(value) or value < 0.0:
                raise InputError(f"weights.{name}: must be a finite number >= 0, got {value}")
            if "_scale" in name and value == 0.0:
                raise InputError(f"weights.{name}: a scale must be positive")


def scenario_objective(
    metrics: dict[str, np.ndarray],
    success: np.ndarray,
    *,
    fail_time_s: np.ndarray,
    duration_s: float,
    has_steps: bool,
    weights: ObjectiveWeights = ObjectiveWeights(),
) -> np.ndarray:
    """J_s per sample (B,). A step that never rises or settles counts as 2 x duration."""
    late = 2.0 * duration_s
    j = weights.steady_state_error * np.nan_to_num(
        metrics["steady_state_error_deg"] / weights.steady_state_error_scale_deg, nan=np.inf
    )
    if has_steps:
        rise = np.where(np.isnan(metrics["rise_time_s"]), late, metrics["rise_time_s"])
        settle = np.where(np.isnan(metrics["settling_time_s"]), late, metrics["settling_time_s"])
        j = j + weights.rise_time * rise / weights.rise_time_scale_s
        j = j + weights.overshoot * metrics["overshoot_pct"] / weights.overshoot_scale_pct
        if weights.settling_time:
            j = j + weights.settling_time * settle / weights.settling_time_scale_s
    j = j + tracking_terms(metrics, duration_s, weights)
    if weights.saturation:
        j = j + weights.saturation * metrics["saturated_fraction"]
    if weights.chattering:  # total variation of the torque command per second
        rate = metrics["chattering_nm"] / duration_s / weights.chattering_scale_nm_per_s
        j = j + weights.chattering * rate
    failed = ~success | ~np.isfinite(j)
    penalty = FAILURE_PENALTY * (2.0 - np.clip(fail_time_s / duration_s, 0.0, 1.0))
    return np.where(failed, penalty, j)


def tracking_terms(
    metrics: dict[str, np.ndarray], duration_s: float, weights: ObjectiveWeights
) -> np.ndarray | float:
    """A trajectory's terms: its path's RMS error and its goal settling time (a goal
    never settled counts as 2 x duration); 0 without a trajectory (NaN metrics)."""
    rms = metrics.get("path_rms_error_deg")
    if rms is None or np.all(np.isnan(rms)):
        return 0.0
    settle = metrics["goal_settling_time_s"]
    settle = np.where(np.isnan(settle), 2.0 * duration_s, settle)
    path = weights.path_error * rms / weights.path_error_scale_deg
    return path + weights.goal_settling * settle / weights.goal_settling_scale_s
