"""Whole-arm identification from a torque log: `identify_arm`.

The pipeline: the base projection of the URDF's arm (`base`), the both-sides filtered
regression of the log's first `FIT_SHARE` (`regression`), its least-squares solution with
Newey-West intervals (`ident.uncertainty`; the joints' scores at one instant add into one
row, and the bandwidth follows the residual's correlation that the filter makes), the
physically consistent bodies nearest it (`consistency`), the mass matrix of those bodies
checked positive definite on the log's poses (pinocchio's `crba`), and the torque of the
log's last quarter predicted by them (pinocchio's `rnea` plus the friction) against the
torque's noise floor.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from gaintune.ident.arm.base import BaseProjection, base_projection
from gaintune.ident.arm.consistency import ConsistentFit, consistent_fit
from gaintune.ident.arm.records import ArmLog
from gaintune.ident.arm.regression import (
    FRICTION_PARAMETERS,
    PREDICTION_CUTOFF_HZ,
    PREDICTION_GUARD_S,
    Regression,
    prediction_filter,
    sliding,
    smooth_motion,
    solve,
    stacked_regression,
)
from gaintune.ident.gate import FitError
from gaintune.ident.uncertainty import Z95, hac_covariance_of_scores
from gaintune.sim.calibration import FittedValue

FIT_SHARE = 0.75  # the first three quarters fitted, the last predicted
MAX_CONDITION = 1e8  # of the used regression's columns (scaled): above, refused
POSE_STRIDE = 10  # every 10th pose of the log checked for a positive definite M(q)


@dataclass(frozen=True)
class JointValidation:
    """One joint's held-out torque: the prediction's RMS error and the noise floor."""

    rms_error_nm: float
    noise_floor_nm: float  # the torque's content above the filter's band, as white noise

    @property
    def ratio(self) -> float:
        return self.rms_error_nm / self.noise_floor_nm


@dataclass(frozen=True, kw_only=True)
class ArmFit:
    joints: tuple[str, ...]
    projection: BaseProjection
    base_ls: dict[str, FittedValue]  # least squares, Newey-West 95 % intervals
    base_consistent: np.ndarray  # (r,) of the consistent bodies
    friction: dict[str, dict[str, FittedValue]]  # joint -> coulomb, viscous, offset
    model: pin.Model  # the URDF's arm with the consistent bodies
    consistency: ConsistentFit
    min_mass_eigenvalue: float  # over the log's poses, kg m^2
    validation: dict[str, JointValidation]
    condition_number: float
    rms_residual_nm: float  # of the filtered fit
    bandwidth: int  # Newey-West's lag window, samples
    samples_fitted: int
    samples_validated: int


def _scaled_condition(x: np.ndarray) -> float:
    """The condition number of x with its columns scaled to unit norm."""
    norms = np.linalg.norm(x, axis=0)
    if np.any(norms == 0.0):
        return float("inf")
    return float(np.linalg.cond(x / norms))


def _intervals(
    regression: Regression, solution: np.ndarray, residual: np.ndarray
) -> tuple[np.ndarray, int]:
    """The solution's standard errors by Newey-West over instants."""
    x = np.where(regression.used[:, None], regression.columns, 0.0)
    per_row = x * residual[:, None]
    scores = per_row.reshape(regression.samples, regression.joints, -1).sum(axis=1)
    covariance, lag = hac_covariance_of_scores(scores, x.T @ x)
    return np.sqrt(np.maximum(np.diag(covariance), 0.0)), lag


def _fitted(value: float, sigma: float, unit: str) -> FittedValue:
    return FittedValue(
        value=value, ci95_low=value - Z95 * sigma, ci95_high=value + Z95 * sigma, unit=unit
    )


def calibrated_model(model: pin.Model, standard: np.ndarray) -> pin.Model:
    """A copy of the model with each moving body's inertia from theta."""
    out = model.copy()
    for j in range(1, model.njoints):
        out.inertias[j] = pin.Inertia.FromDynamicParameters(standard[10 * (j - 1) : 10 * j])
    return out


def min_mass_eigenvalue(model: pin.Model, position_rad: np.ndarray) -> float:
    """The smallest eigenvalue of M(q) (pinocchio's crba) over the poses."""
    data = model.createData()
    lowest = np.inf
    for q in position_rad[::POSE_STRIDE]:
        mass = pin.crba(model, data, q)
        mass = np.triu(mass) + np.triu(mass, 1).T  # crba fills the upper triangle
        lowest = min(lowest, float(np.linalg.eigvalsh(mass)[0]))
    return lowest


def friction_torque(friction: np.ndarray, velocity_rad_s: np.ndarray) -> np.ndarray:
    """(N, n) f_c sgn(q') + f_v q' + o per joint (the exact sign); friction (3 n) per
    joint in order."""
    f = friction.reshape(-1, 3)
    return f[:, 0] * np.sign(velocity_rad_s) + f[:, 1] * velocity_rad_s + f[:, 2]


def validate(model: pin.Model, friction: np.ndarray, log: ArmLog) -> dict[str, JointValidation]:
    """Each joint's RMS error of the predicted torque on `log` against the measured one,
    and its noise floor. The prediction runs on the low-passed angle's derivatives; it is
    compared half a period later (the effort at sample k is held over [k, k+1)), the
    mean of the predictions at k and k+1. The noise floor is the RMS of the torque minus
    its low-passed self (the prediction's filter, cutoff f_c), divided by
    sqrt(1 - 2 f_c h): white noise's full-band RMS."""
    motion = smooth_motion(log)
    data = model.createData()
    predicted = np.array(
        [
            pin.rnea(model, data, q, v, a)
            for q, v, a in zip(
                motion.position_rad, motion.velocity_rad_s, motion.acceleration_rad_s2, strict=True
            )
        ]
    ) + friction_torque(friction, motion.velocity_rad_s)
    at_half = 0.5 * (predicted[:-1] + predicted[1:])
    inner = slice(motion.edge, log.samples - 1 - motion.edge)
    error = (log.effort_nm[:-1] - at_half)[inner]
    moving = sliding(motion.velocity_rad_s, log.step_s, PREDICTION_GUARD_S)[:-1][inner]
    effort = log.effort_nm
    high = (effort - prediction_filter(log.step_s)(effort.T).T)[:-1][inner]
    band = 1.0 - 2.0 * PREDICTION_CUTOFF_HZ * log.step_s
    return {
        name: JointValidation(
            float(np.sqrt(np.mean(error[moving[:, j], j] ** 2))),
            float(np.sqrt(np.mean(high[moving[:, j], j] ** 2) / band)),
        )
        for j, name in enumerate(log.joints)
    }


def identify_arm(model: pin.Model, log: ArmLog) -> ArmFit:
    """The base parameters, friction and consistent bodies of the arm from its log."""
    names = tuple(model.names[1:])
    if log.joints != names:
        raise FitError(f"log: joints {', '.join(log.joints)}; the URDF's are {', '.join(names)}")
    projection = base_projection(model)
    split = int(FIT_SHARE * log.samples)
    fit_log, held_out = log.part(0, split), log.part(split, log.samples)
    regression = stacked_regression(model, projection, fit_log)
    used_rows = regression.columns[regression.used]
    condition = _scaled_condition(used_rows)
    if not condition < MAX_CONDITION:
        raise FitError(
            f"fit: the log does not excite the {projection.rank} base parameters and the "
            f"friction apart (condition number {condition:.3g}); excite more "
            "(gaintune excite --arm)"
        )
    solution, residual = solve(regression)
    sigma, lag = _intervals(regression, solution, residual)
    consistency = consistent_fit(model, projection, solution, used_rows.T @ used_rows)
    calibrated = calibrated_model(model, consistency.standard)
    r = projection.rank
    base_ls = {
        name: _fitted(float(solution[i]), float(sigma[i]), "")
        for i, name in enumerate(projection.names)
    }
    friction = {
        joint: {
            kind: _fitted(float(consistency.friction[3 * j + i]), float(sigma[r + 3 * j + i]), unit)
            for i, (kind, unit) in enumerate(FRICTION_PARAMETERS.items())
        }
        for j, joint in enumerate(names)
    }
    return ArmFit(
        joints=names,
        projection=projection,
        base_ls=base_ls,
        base_consistent=consistency.base,
        friction=friction,
        model=calibrated,
        consistency=consistency,
        min_mass_eigenvalue=min_mass_eigenvalue(calibrated, log.position_rad),
        validation=validate(calibrated, consistency.friction, held_out),
        condition_number=condition,
        rms_residual_nm=float(np.sqrt(np.mean(residual[regression.used] ** 2))),
        bandwidth=lag,
        samples_fitted=fit_log.samples,
        samples_validated=held_out.samples,
    )
