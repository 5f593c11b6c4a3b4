"""The whole-arm regression: the log's motion, the stacked base regressor with each
joint's friction, and its least-squares solution.

Per joint j, while it slides (|q'_j| above `SLIDING_RAD_S`),

    tau_j = Y_b,j(q, q', q'') beta + f_c,j sgn(q'_j) + f_v,j q'_j + o_j

with beta the base parameters (`base`), f_c the Coulomb friction with the exact sign of
q', f_v the viscous friction and o a constant offset (a torque sensor's bias, an
unmodelled spring's mean). The derivatives are the joint path's (`ident.regression`):
each angle smoothed by a zero-phase Savitzky-Golay filter over `DERIVATIVE_WINDOW_S`, then
central first and second differences, the torque the mean held over the two periods about
each sample (`held_torque`). Every regressor column and the torque then pass through the
same zero-phase low-pass (`both_sides_filter`), which keeps the equation (it is linear in
the parameters) and cuts the acceleration's noise.

Where a joint is slow the equation does not hold: the sign is ill-defined, a joint that
sticks has whatever friction holds it, and the friction's jump at a reversal is a step in
q'' that the smoothed q'' spreads over the derivative's window. So each joint's row is
zeroed, on both sides, at every sample within `SLIDING_GUARD_S` of one where its |q'| is
below `SLIDING_RAD_S` (`sliding`), before the low-pass: 0 = 0 holds there exactly, so the
filtered equation still holds on every row, and no filtered row carries a reversal's
error spread over the filter's 0.2 s response. A smooth sign (tanh of q' over a chosen
width) in its place is a model of friction no joint is known to follow: on an arm with
exact Coulomb friction it biased Coulomb by 6-9 % and the held-out torque to 1.3-4.9x the
noise (docs/identification.md).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from scipy.ndimage import minimum_filter1d

from gaintune.ident.arm.base import BaseProjection, regressor
from gaintune.ident.arm.records import ArmLog
from gaintune.ident.regression import (
    BOTH_SIDES_CUTOFF_HZ,
    DERIVATIVE_WINDOW_S,
    both_sides_filter,
    central_differences,
    held_torque,
    smoothed_angle,
    zero_phase_lowpass,
)

FRICTION_PARAMETERS = {"coulomb": "Nm", "viscous": "Nm s/rad", "offset": "Nm"}
# the low-pass's transient at each end of a log (about three of its time constants at
# BOTH_SIDES_CUTOFF_HZ) is left out of the fit and of the validation
EDGE_S = 0.3
# a joint's rows count (fit and validation) where |q'| is above this at every sample
# within the guard: five times the joint fit's rest threshold (AT_REST_RAD_S), so a
# reversal at a few rad/s^2 is left out over about the derivative's 20 ms window; a
# stuck joint's speed (the tests' plant: a chatter below 0.003 rad/s) is well under it.
# Measured on the tests' UR5: 0.01 and 0.1 rad/s give friction and held-out ratios
# within 1 % of 0.05's, and 32-33 of the 36 base parameters within 5 % (0.05: 33).
SLIDING_RAD_S = 0.05
# the fit's guard: half of DERIVATIVE_WINDOW_S, the reach of the smoothed q'' (a reversal
# within it is in the sample's q'')
SLIDING_GUARD_S = 0.5 * DERIVATIVE_WINDOW_S
# the validation's guard: the prediction filter's (PREDICTION_CUTOFF_HZ) reach, 90 % of
# its impulse response's absolute area within 30 ms
PREDICTION_GUARD_S = 0.03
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
    return _differenced(smoothed_angle(log.position_rad, log.step_s), log.step_s)


def _differenced(q: np.ndarray, step_s: float) -> Motion:
    velocity, acceleration = central_differences(q, step_s)
    return Motion(q, velocity, acceleration, _edge(step_s))


def _edge(step_s: float) -> int:
    return round(EDGE_S / step_s)


def prediction_filter(step_s: float) -> Callable[[np.ndarray], np.ndarray]:
    """The zero-phase low-pass (`PREDICTION_CUTOFF_HZ`) of the angle a prediction runs on."""
    return zero_phase_lowpass(PREDICTION_CUTOFF_HZ, step_s, PREDICTION_ORDER)


def smooth_motion(log: ArmLog) -> Motion:
    """q, q', q'' from the angle low-passed by `prediction_filter` (zero phase) before
    differencing: the states a prediction is computed on."""
    h = log.step_s
    return _differenced(prediction_filter(h)(log.position_rad.T).T, h)


def raw_columns(
    model: pin.Model,
    projection: BaseProjection,
    motion: Motion,
    coulomb_sign: Callable[[np.ndarray], np.ndarray] = np.sign,
) -> np.ndarray:
    """The unfiltered columns (N, n, r + 3 n): Y B^+ on the base set, then each joint's
    sgn(q') (exact, 0 at q' = 0; `coulomb_sign` in its place for a design's smooth
    cost), q' and 1 in its own row."""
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
    out[:, joint, r + 3 * joint] = coulomb_sign(motion.velocity_rad_s)
    out[:, joint, r + 3 * joint + 1] = motion.velocity_rad_s
    out[:, joint, r + 3 * joint + 2] = 1.0
    return out


def sliding(velocity_rad_s: np.ndarray, step_s: float, guard_s: float) -> np.ndarray:
    """(N, n) bool: each joint's |q'| above `SLIDING_RAD_S` at every sample within
    guard_s of this one (the samples where its friction is f_c sgn(q') + f_v q')."""
    size = 2 * round(guard_s / step_s) + 1
    slowest = minimum_filter1d(np.abs(velocity_rad_s), size, axis=0, mode="nearest")
    return slowest > SLIDING_RAD_S


def stacked_regression(model: pin.Model, projection: BaseProjection, log: ArmLog) -> Regression:
    """The both-sides filtered regression of the whole log, each joint's rows zeroed
    before the filter where it is not `sliding`."""
    motion = motion_of(log)
    columns = raw_columns(model, projection, motion)
    used = sliding(motion.velocity_rad_s, log.step_s, SLIDING_GUARD_S)
    columns[~used] = 0.0
    smooth = both_sides_filter(log.step_s)
    samples, n, width = columns.shape
    filtered = smooth(columns.reshape(samples, n * width).T).T.reshape(samples, n, width)
    torque = _filtered_torque(log, used)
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


def _filtered_torque(log: ArmLog, used: np.ndarray) -> np.ndarray:
    """(N, n) each joint's held torque, zero where not `used`, through the both-sides
    filter."""
    smooth = both_sides_filter(log.step_s)
    held = np.column_stack([held_torque(column) for column in log.effort_nm.T])
    return np.column_stack([smooth(column) for column in np.where(used, held, 0.0).T])


def solve(regression: Regression) -> tuple[np.ndarray, np.ndarray]:
    """(the least-squares parameters, the residual with zeros at the rows not used)."""
    mask = regression.used[:, None]
    x = np.where(mask, regression.columns, 0.0)
    y = np.where(regression.used, regression.torque_nm, 0.0)
    solution, *_ = np.linalg.lstsq(x, y, rcond=None)
    return solution, y - x @ solution
