"""The whole-arm regression: the log's motion, the stacked base regressor with each
joint's friction, and its least-squares solution.

Per joint j, while it moves,

    tau_j = Y_b,j(q, q', q'') beta + f_c,j sgn(q'_j) + f_v,j q'_j + o_j

with beta the base parameters (`base`), f_c the Coulomb friction, smooth:
sgn(q') is tanh(q' / `COULOMB_WIDTH_RAD_S`) (a real joint's friction passes through zero
over a presliding range instead of jumping, and a jump's acceleration step cannot be seen
in a filtered q''), f_v the viscous friction and o a constant offset
(a torque sensor's bias, an unmodelled spring's mean). The derivatives are the joint
path's (`ident.regression`): each angle smoothed by a zero-phase Savitzky-Golay filter
over `DERIVATIVE_WINDOW_S`, then central first and second differences, the torque the
mean held over the two periods about each sample (`held_torque`). Every regressor column
and the torque then pass through the same zero-phase low-pass (`both_sides_filter`), which
keeps the equation (it is linear in the parameters) and cuts the acceleration's noise.
A joint's rows where it is nearly at rest are zeroed (its friction is there whatever
holds it), as the joint path leaves those samples out.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin
from scipy.signal import butter, savgol_filter, sosfiltfilt

from gaintune.ident.arm.base import BaseProjection, regressor
from gaintune.ident.arm.records import ArmLog
from gaintune.ident.regression import (
    AT_REST_RAD_S,
    BOTH_SIDES_CUTOFF_HZ,
    DERIVATIVE_WINDOW_S,
    both_sides_filter,
    held_torque,
)

FRICTION_PARAMETERS = {"coulomb": "Nm", "viscous": "Nm s/rad", "offset": "Nm"}
# the low-pass's transient at each end of a log (about three of its time constants at
# BOTH_SIDES_CUTOFF_HZ) is left out of the fit and of the validation
EDGE_S = 0.3
COULOMB_WIDTH_RAD_S = 0.1  # the smooth sign's width: tanh(1) of f_c at this speed
# after the low-pass, every `decimation`-th sample is kept for the fit, the rate kept at
# least this many times the cutoff (10 Hz: 80 Hz, every 12th sample of a 1 kHz log): the
# filter is the anti-aliasing filter, and the Newey-West window shrinks with the rows
KEPT_RATE_PER_CUTOFF = 8.0
# a prediction of the torque (validation) runs on the angle low-passed here, above the
# fit's 10 Hz: wide enough for the torque's content, narrow enough for the noise of q''
PREDICTION_CUTOFF_HZ = 25.0
PREDICTION_ORDER = 4


@dataclass(frozen=True)
class Motion:
    """The log's angles and their estimated derivatives, (N, n) each."""

    position_rad: np.ndarray
    velocity_rad_s: np.ndarray
    acceleration_rad_s2: np.ndarray
    edge: int  # samples at each end left out: the filters' transients (EDGE_S)


@dataclass(frozen=True)
class Regression:
    """The filtered regression, rows sample-major (row k n + j: sample k, joint j)."""

    columns: np.ndarray  # (N n, r + 3 n): base parameters, then friction per joint
    torque_nm: np.ndarray  # (N n,)
    used: np.ndarray  # (N n,) bool: the joint moving, away from the filters' edges
    samples: int
    joints: int


def motion_of(log: ArmLog) -> Motion:
    """q, q', q'' by the joint path's smoothing and central differences."""
    h = log.step_s
    window = max(7, 2 * round(DERIVATIVE_WINDOW_S / h / 2) + 1)
    q = savgol_filter(log.position_rad, window, 3, axis=0)
    step = np.diff(q, axis=0) / h
    zero = np.zeros((1, q.shape[1]))
    v_next = np.vstack([step, zero])
    v_before = np.vstack([zero, step])
    return Motion(q, 0.5 * (v_next + v_before), (v_next - v_before) / h, _edge(h))


def _edge(step_s: float) -> int:
    return round(EDGE_S / step_s)


def prediction_filter(step_s: float) -> Any:
    """The zero-phase low-pass (`PREDICTION_CUTOFF_HZ`) of the angle a prediction runs on."""
    sos = butter(PREDICTION_ORDER, PREDICTION_CUTOFF_HZ, fs=1.0 / step_s, output="sos")
    return lambda signal: sosfiltfilt(sos, signal)


def smooth_motion(log: ArmLog) -> Motion:
    """q, q', q'' from the angle low-passed by `prediction_filter` (zero phase) before
    differencing: the states a prediction is computed on."""
    h = log.step_s
    q = prediction_filter(h)(log.position_rad.T).T
    step = np.diff(q, axis=0) / h
    zero = np.zeros((1, q.shape[1]))
    v_next = np.vstack([step, zero])
    v_before = np.vstack([zero, step])
    return Motion(q, 0.5 * (v_next + v_before), (v_next - v_before) / h, _edge(h))


def raw_columns(model: pin.Model, projection: BaseProjection, motion: Motion) -> np.ndarray:
    """The unfiltered columns (N, n, r + 3 n): Y B^+ on the base set, then each joint's
    sgn(q'), q' and 1 in its own row."""
    data = model.createData()
    samples, n = motion.position_rad.shape
    r = projection.rank
    out = np.zeros((samples, n, r + 3 * n))
    for k in range(samples):
        y = regressor(
            model,
            data,
            motion.position_rad[k],
            motion.velocity_rad_s[k],
            motion.acceleration_rad_s2[k],
        )
        out[k, :, :r] = y[:, projection.independent]
    joint = np.arange(n)
    out[:, joint, r + 3 * joint] = smooth_sign(motion.velocity_rad_s)
    out[:, joint, r + 3 * joint + 1] = motion.velocity_rad_s
    out[:, joint, r + 3 * joint + 2] = 1.0
    return out


def smooth_sign(velocity_rad_s: np.ndarray) -> np.ndarray:
    """The Coulomb friction's direction: tanh(q' / COULOMB_WIDTH_RAD_S)."""
    return np.tanh(velocity_rad_s / COULOMB_WIDTH_RAD_S)


def stacked_regression(model: pin.Model, projection: BaseProjection, log: ArmLog) -> Regression:
    """The both-sides filtered regression of the whole log."""
    motion = motion_of(log)
    columns = raw_columns(model, projection, motion)
    smooth = both_sides_filter(log.step_s)
    samples, n, width = columns.shape
    filtered = smooth(columns.reshape(samples, n * width).T).T.reshape(samples, n, width)
    torque = _filtered_torque(log)
    used = np.abs(motion.velocity_rad_s) > AT_REST_RAD_S
    used[: motion.edge] = used[-motion.edge :] = False
    every = decimation(log.step_s)
    kept = filtered[::every]
    return Regression(
        kept.reshape(-1, width),
        torque[::every].reshape(-1),
        used[::every].reshape(-1),
        kept.shape[0],
        n,
    )


def decimation(step_s: float) -> int:
    """How many samples of the filtered log one row of the fit stands for."""
    return max(1, int(1.0 / (step_s * KEPT_RATE_PER_CUTOFF * BOTH_SIDES_CUTOFF_HZ)))


def _filtered_torque(log: ArmLog) -> np.ndarray:
    """(N, n) each joint's held torque through the both-sides filter."""
    smooth = both_sides_filter(log.step_s)
    return np.column_stack([smooth(held_torque(column)) for column in log.effort_nm.T])


def solve(regression: Regression) -> tuple[np.ndarray, np.ndarray]:
    """(the least-squares parameters, the residual with zeros at the rows not used)."""
    mask = regression.used[:, None]
    x = np.where(mask, regression.columns, 0.0)
    y = np.where(regression.used, regression.torque_nm, 0.0)
    solution, *_ = np.linalg.lstsq(x, y, rcond=None)
    return solution, y - x @ solution
