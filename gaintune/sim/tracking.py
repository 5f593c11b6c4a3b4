"""Tracking metrics of a trajectory reference, beside the step metrics (`sim.metrics`).

Along the path, from the start to the goal (the control step at the last waypoint's
time, `sim.trajectory.Goal`), both included:
- path_max_error_deg: max |e|,
- path_rms_error_deg: sqrt(mean e^2);
at the goal:
- goal_error_deg: |e| at the goal step,
- goal_settling_time_s: from the goal to the first sample after the last one with
  |e| > goal tolerance (the JTC's goal check counts |e| > tolerance as outside); 0 if the
  error is inside at the goal and stays there, NaN if it is still outside at the end.
NaN for a reference without a goal (a step, a sine).

They are computed from the recorded error (float32, what the closed loop records), not
on the fly as the step metrics are: the runner records every sample of a run whose
reference is a trajectory (`sim.runner`), which costs 8 bytes per sample and step.
"""

from __future__ import annotations

import numpy as np

from gaintune.sim.trajectory import Goal

TRACKING_KEYS = (
    "path_max_error_deg",
    "path_rms_error_deg",
    "goal_error_deg",
    "goal_settling_time_s",
)


def path_metrics(t: np.ndarray, error_rad: np.ndarray, goal: Goal | None) -> dict[str, np.ndarray]:
    """The tracking metrics of responses with error (B, N) = reference - y on instants t."""
    error = np.abs(np.atleast_2d(np.asarray(error_rad, dtype=float)))
    batch = error.shape[0]
    if goal is None or not 0 <= goal.step < error.shape[1]:
        return no_path_metrics(batch)
    path = error[:, : goal.step + 1]
    return {
        "path_max_error_deg": np.degrees(path.max(axis=1)),
        "path_rms_error_deg": np.degrees(np.sqrt(np.mean(path**2, axis=1))),
        "goal_error_deg": np.degrees(error[:, goal.step]),
        "goal_settling_time_s": goal_settling_time_s(t, error, goal),
    }


def no_path_metrics(batch: int) -> dict[str, np.ndarray]:
    """The tracking metrics of B samples of a reference without a goal: NaN."""
    return {key: np.full(batch, np.nan) for key in TRACKING_KEYS}


def goal_settling_time_s(t: np.ndarray, error_abs: np.ndarray, goal: Goal) -> np.ndarray:
    """(B,) time from the goal step until |e| stays within the goal tolerance."""
    after = error_abs[:, goal.step :]
    outside = (after > goal.tolerance_rad) | ~np.isfinite(after)
    steps = after.shape[1]
    # index of the last sample outside, -1 where none is
    last_out = np.where(outside.any(axis=1), steps - 1 - np.argmax(outside[:, ::-1], axis=1), -1)
    settled = last_out + 1
    times = t[goal.step + np.minimum(settled, steps - 1)] - t[goal.step]
    return np.where(settled < steps, times, np.nan)
