"""Whole-arm identification from a reference log, where no torque is logged:
`identify_arm_reference`.

The output-error fit of `ident.fit` with the whole arm in the loop: the log's references
drive the base scenario in arm mode (`ident.arm.replay`), with the controller and gains
that ran, and least squares (`ident.searches.least_squares_from`, a forward-difference
Jacobian, every start side by side: `ident.side_by_side`) moves each joint's Coulomb and
viscous friction and the arm's inertia scale until the simulated angles of all joints
match the logged ones over the log's first three quarters.

What the fit can tell apart is what changes the angle under closed-loop control: a
joint's friction acts on that joint's own error (Coulomb where it reverses, viscous in
proportion to its speed), the inertia scale on every joint's response to the
reference's accelerations. The links' inertial parameters, which a torque log
determines (`ident.arm.identify`), act through the controllers' stiffness and mostly
cancel in the angle: a reference log cannot separate them, so the URDF's are kept.

Accepted by the gate of the joint fit (`ident.gate`) on each joint's angle: its R^2 of the
tracking error, the whiteness of its residual and its prediction of the held-out last
quarter; a joint that fails a check refuses the fit (one line each) unless forced. The
95 % intervals are Newey-West's on the Jacobian, the joints' scores at one instant added
into one row (`ident.uncertainty.hac_covariance_of_scores`), as the torque fit does.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import partial

import numpy as np

from gaintune.ident.arm.records import ArmReferenceLog
from gaintune.ident.arm.replay import ArmParameter, ArmReplay, arm_parameters
from gaintune.ident.fit import fitted_values, require_determined, unit_starts
from gaintune.ident.gate import (
    VALIDATION_FRACTION,
    Assessment,
    assess,
    failed,
    r_squared_of,
    refusal,
)
from gaintune.ident.log_records import RobotLog
from gaintune.ident.searches import Differenced, cheapest, least_squares_from
from gaintune.ident.side_by_side import side_by_side
from gaintune.ident.uncertainty import LAGS, hac_covariance_of_scores
from gaintune.sim.calibration import Calibration, FitCheck, FittedValue
from gaintune.sim.scenario import Friction, Scenario


@dataclass(frozen=True, kw_only=True)
class ArmReferenceFit:
    # the base with the fitted inertia scale and the record of the fit, its friction left
    # to the robot's URDF: the calibrated URDF written with it holds the fitted friction
    scenario: Scenario
    joints: tuple[str, ...]
    fitted: dict[str, FittedValue]  # coulomb.<joint>, viscous.<joint>, inertia_scale
    friction: dict[str, tuple[float, float]]  # joint -> (coulomb Nm, viscous Nm s/rad)
    assessments: dict[str, Assessment]  # each joint's gate figures and checks
    simulated_rad: np.ndarray  # (N, J) the fitted plant's replay of the whole log
    rms_residual_rad: float  # over every joint and the whole log
    r_squared: float  # of every joint's tracking error together
    bandwidth: int  # Newey-West's lag window, samples
    evaluations: int  # candidate plants simulated
    runs: int  # arm-mode runs they took (one per inertia scale asked at once)
    forced: list[str]  # the lines of the checks that failed, if forced


def _joint_log(log: ArmReferenceLog, j: int) -> RobotLog:
    return RobotLog(log.source, log.time_s, log.position_rad[:, j], log.reference_rad[:, j])


def _search(
    replay: ArmReplay, params: list[ArmParameter], starts: int, seed: int
) -> tuple[np.ndarray, np.ndarray]:
    """(u, Jacobian (N J, k)) of the best of the least-squares searches from the base's
    values and `starts - 1` seeded random starts, side by side."""
    tasks = [
        partial(least_squares_from, delay=None, u0=u0)
        for u0 in unit_starts(replay.unit_start(), starts, seed)
    ]
    fits, _ = side_by_side(tasks, replay.residuals)
    u = fits[cheapest(fits)][0]
    return u, Differenced(replay.residuals, None).jacobian(u)


def identify_arm_reference(
    base: Scenario,
    log: ArmReferenceLog,
    controller: tuple[str, dict[str, float]],
    fit: Sequence[str],
    *,
    starts: int = 1,
    seed: int = 0,
    force: bool = False,
    progress: Callable[[str], None] | None = None,
) -> ArmReferenceFit:
    """Fit the named parameters (`ident.arm.replay.ARM_FIT_NAMES`) of the arm-mode `base`
    to the first three quarters of the log, and accept the fit by each joint's checks on
    the whole log; FitError if a parameter is undetermined, GateError if a check fails
    (unless `force`: then the record lists the failed lines)."""
    fit_samples = log.samples - round(VALIDATION_FRACTION * log.samples)
    params = arm_parameters(base, log.joints, fit)
    replay = ArmReplay(base, log.head(fit_samples), controller, params)
    if progress is not None:
        progress(
            f"fitting {len(params)} parameters of {len(log.joints)} joints in arm mode "
            f"from {starts} start{'s' if starts > 1 else ''}"
        )
    u, jac = _search(replay, params, starts, seed)
    whole = ArmReplay(base, log, controller, params)
    simulated = whole.simulate_many([whole.values(u)])[0]
    assessed = {
        joint: assess(simulated[:, j], _joint_log(log, j), fit_samples)
        for j, joint in enumerate(log.joints)
    }
    refused = [f"{joint}: {line}" for joint, a in assessed.items() for line in failed(a.checks)]
    if refused and not force:
        raise refusal(refused)
    require_determined(params, jac)
    residual = np.column_stack([a.residual_rad[:fit_samples] for a in assessed.values()])
    # the joints' scores at one instant add into one row (the residual is time-major)
    by_instant = jac.reshape(fit_samples, len(log.joints), -1)
    scores = np.einsum("tjk,tj->tk", by_instant, residual)
    covariance, bandwidth = hac_covariance_of_scores(scores, jac.T @ jac)
    fitted = fitted_values(params, u, covariance)
    values = whole.values(u)
    friction = {
        joint: (float(values.coulomb_nm[j]), float(values.viscous_nm_s[j]))
        for j, joint in enumerate(log.joints)
    }
    everything = simulated - log.position_rad
    rms = math.sqrt(float(np.mean(everything**2)))
    r_squared = r_squared_of(
        float(np.sum(everything**2)), (log.position_rad - log.reference_rad).ravel()
    )
    record = _record(log, fitted, assessed, (rms, r_squared), bandwidth=bandwidth, forced=refused)
    scenario = base.replace(
        inertia_scale=values.inertia_scale,
        # each joint's friction is its URDF's: the calibrated URDF carries the fitted one
        friction=Friction(feedforward_fraction=base.friction.feedforward_fraction).model_dump(),
        calibration=record.model_dump(),
    )
    return ArmReferenceFit(
        scenario=scenario,
        joints=log.joints,
        fitted=fitted,
        friction=friction,
        assessments=assessed,
        simulated_rad=simulated,
        rms_residual_rad=rms,
        r_squared=r_squared,
        bandwidth=bandwidth,
        evaluations=replay.evaluations + whole.evaluations,
        runs=replay.runs + whole.runs,
        forced=refused,
    )


def _record(
    log: ArmReferenceLog,
    fitted: dict[str, FittedValue],
    assessed: dict[str, Assessment],
    figures: tuple[float, float],
    *,
    bandwidth: int,
    forced: list[str],
) -> Calibration:
    """The calibrated scenario's record: the pooled figures, and every joint's checks
    as `<check>.<joint>`; Ljung-Box's Q and p of the least white joint."""
    worst = max(assessed.values(), key=lambda a: a.whiteness.ljung_box_q).whiteness
    rms, r_squared = figures
    return Calibration(
        log=log.source,
        samples=log.samples,
        rms_residual_rad=rms,
        r_squared=r_squared,
        fitted=fitted,
        fit_samples=next(iter(assessed.values())).fit_samples,
        whiteness_lags=LAGS,
        ljung_box_q=worst.ljung_box_q,
        ljung_box_p=worst.ljung_box_p,
        interval_bandwidth_samples=bandwidth,
        checks={
            f"{c.name}.{joint}": FitCheck(figure=c.figure, threshold=c.threshold, passed=c.passed)
            for joint, a in assessed.items()
            for c in a.checks
        },
        forced=forced,
    )


def reference_fit_report(fit: ArmReferenceFit) -> dict[str, object]:
    """The fit as a JSON-ready dict (`arm_fit.json` of `identify --arm --scenario`):
    every fitted value with its 95 % interval, each joint's checks, the pooled figures."""
    return {
        "matched": "angle",
        "joints": list(fit.joints),
        "fitted": {name: v.model_dump() for name, v in fit.fitted.items()},
        "checks": {
            joint: {
                c.name: {"figure": c.figure, "threshold": c.threshold, "passed": c.passed}
                for c in a.checks
            }
            for joint, a in fit.assessments.items()
        },
        "rms_residual_rad": fit.rms_residual_rad,
        "r_squared": fit.r_squared,
        "newey_west_bandwidth": fit.bandwidth,
        "samples": {
            "fitted": next(iter(fit.assessments.values())).fit_samples,
            "whole": int(fit.simulated_rad.shape[0]),
        },
        "simulations": {"plants": fit.evaluations, "arm_mode_runs": fit.runs},
        "forced": fit.forced,
    }
