"""Identification from a torque log: the joint's inverse dynamics, linear in its
parameters, fitted by bounded linear least squares.

With the torque applied at the joint logged, eq. (1) for one joint with the friction of
eq. (27), while the joint moves, is linear in the parameters:

    tau - G0(q) = s D0 q'' + m (d1 q'' + g1(q)) + f_c sgn(q') + f_v q'

D0 and G0 are the model's inertia and gravity (the scenario's URDF), s its inertia scale,
m a point mass at the payload frame with d1 and g1 its unit-mass inertia and gravity
torque (exact: D and G are linear in a point mass), f_c and f_v the Coulomb and viscous
friction. The angle is smoothed by a Savitzky-Golay filter (zero phase) over about
20 ms and differenced, then every regressor column and the torque pass through the same
zero-phase low-pass (10 Hz, `both_sides_filter`): the same filter on both sides keeps the
equation, and the acceleration's noise, which would bias the inertia scale low, is cut
(`benchmarks/torque_bias.py` measures what remains). Samples where the joint is nearly at
rest are left out (there the friction is whatever holds it, eq. (27) does not apply).
`scipy.optimize.lsq_linear` keeps the values physical (s > 0, the rest >= 0); the 95 %
intervals are 1.96 sigma of the regression (s^2 (X^T X)^-1, white residuals assumed).
The delay and the actuator act on the command, which such a log does not hold: fit those
from a reference log.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from scipy.optimize import lsq_linear
from scipy.signal import butter, savgol_filter, sosfiltfilt

from gaintune.ident.fit import calibrated_scenario
from gaintune.ident.gate import MIN_R_SQUARED, FitError, r_squared_of
from gaintune.ident.log import TorqueLog
from gaintune.ident.parameters import simulated_friction, with_friction, with_payload_mass
from gaintune.ident.uncertainty import Z95
from gaintune.sim.calibration import Calibration, FittedValue
from gaintune.sim.robot import cached_joint_dynamics, home_configuration
from gaintune.sim.scenario import Scenario

TORQUE_PARAMETERS = {
    "inertia_scale": "",
    "payload_mass": "kg",
    "coulomb": "Nm",
    "viscous": "Nm s/rad",
}
DERIVATIVE_WINDOW_S = 0.02
AT_REST_RAD_S = 0.01  # below this speed a sample is left out
BOTH_SIDES_CUTOFF_HZ = 10.0  # above the band `gaintune excite` plans (0.5-5 Hz by default)


@dataclass(frozen=True, kw_only=True)
class TorqueFit:
    scenario: Scenario  # the base with the fitted values
    fitted: dict[str, FittedValue]
    rms_residual_nm: float
    r_squared: float  # of the torque, over the samples used
    predicted_nm: np.ndarray  # (N,) the fitted model's torque, NaN where left out
    log: TorqueLog
    samples_used: int


def _regressors(
    base: Scenario, log: TorqueLog
) -> tuple[dict[str, np.ndarray], np.ndarray, np.ndarray]:
    """The columns per parameter, G0(q) and the mask of the samples used."""
    if base.payload is not None and base.payload.t_s > 0.0:
        raise FitError("payload: a payload that arrives during the log cannot be fitted")
    home = home_configuration(base.robot, base.home)
    key = tuple(float(x) for x in home)
    frame = base.payload.frame if base.payload is not None else "tool0"
    nominal = cached_joint_dynamics(base.robot, base.joint, key, 0.0, "")
    unit = cached_joint_dynamics(base.robot, base.joint, key, 1.0, frame)
    h = base.step_s
    window = derivative_window(h)
    if log.samples < 3 * window:
        raise FitError(f"log: {log.samples} samples, too few for a {window}-sample derivative")
    q = smoothed_angle(log.position_rad, h)
    qd, qdd = central_differences(q, h)
    used = np.abs(qd) > AT_REST_RAD_S
    used[: window // 2 + 1] = used[-(window // 2 + 1) :] = False  # the filter's edges
    g0 = nominal.gravity(q)
    columns = {
        "inertia_scale": nominal.inertia_kgm2 * qdd,
        "payload_mass": (unit.inertia_kgm2 - nominal.inertia_kgm2) * qdd + unit.gravity(q) - g0,
        "coulomb": np.sign(qd),
        "viscous": qd,
    }
    smooth = both_sides_filter(h)
    return {name: smooth(column) for name, column in columns.items()}, g0, used


def derivative_window(step_s: float) -> int:
    """The samples of the angle's smoothing before it is differenced: the odd number
    nearest `DERIVATIVE_WINDOW_S`, at least 7."""
    return max(7, 2 * round(DERIVATIVE_WINDOW_S / step_s / 2) + 1)


def smoothed_angle(position_rad: np.ndarray, step_s: float) -> np.ndarray:
    """The angle (N,) or angles (N, n) smoothed along time by a zero-phase cubic
    Savitzky-Golay filter over `derivative_window` samples."""
    return savgol_filter(position_rad, derivative_window(step_s), 3, axis=0)


def central_differences(q: np.ndarray, step_s: float) -> tuple[np.ndarray, np.ndarray]:
    """(q', q'') at each sample of q along its first axis, as a continuous joint moves:
    the central second difference is h^2 times the mean of the two periods'
    accelerations about the sample (exact for torques held over each period, which
    `held_torque` pairs it with), the central first difference its velocity; 0 before
    the first and after the last period."""
    step = np.diff(q, axis=0) / step_s
    zero = np.zeros_like(q[:1])
    v_next = np.concatenate([step, zero])
    v_before = np.concatenate([zero, step])
    return 0.5 * (v_next + v_before), (v_next - v_before) / step_s


def zero_phase_lowpass(
    cutoff_hz: float, step_s: float, order: int = 4
) -> Callable[[np.ndarray], np.ndarray]:
    """A Butterworth low-pass run forwards and backwards (no phase lag), along the last
    axis."""
    sos = butter(order, cutoff_hz, fs=1.0 / step_s, output="sos")
    return lambda signal: sosfiltfilt(sos, signal)


def held_torque(torque_nm: np.ndarray) -> np.ndarray:
    """The torque that the central second difference at sample k sees: the mean of the
    commands held over the periods before and after it (the first sample: its own)."""
    before = np.insert(torque_nm[:-1], 0, torque_nm[0])
    return 0.5 * (before + torque_nm)


def both_sides_filter(step_s: float) -> Callable[[np.ndarray], np.ndarray]:
    """The zero-phase low-pass applied to every regressor column and to the torque alike:
    the equation stays linear in the parameters (the same filter on both sides), while
    the acceleration's noise, which grows as frequency squared, is cut above the band a
    plan excites; without it that noise in a regressor biases its parameter (the inertia
    scale) towards zero."""
    return zero_phase_lowpass(BOTH_SIDES_CUTOFF_HZ, step_s)


def identify_torque(base: Scenario, log: TorqueLog, fit: Sequence[str]) -> TorqueFit:
    """Fit the named parameters of `base` to a torque log; the others keep the base's."""
    names = _fitted_names(base, fit)
    columns, g0, used = _regressors(base, log)
    coulomb, viscous = simulated_friction(base)
    known = {
        "inertia_scale": base.inertia_scale,
        "payload_mass": base.payload.mass_kg if base.payload is not None else 0.0,
        "coulomb": coulomb,
        "viscous": viscous,
    }
    smooth = both_sides_filter(base.step_s)
    applied = smooth(held_torque(log.torque_nm))
    target = applied - smooth(g0)
    for name, value in known.items():
        if name not in names:
            target = target - value * columns[name]
    x = np.column_stack([columns[n] for n in names])[used]
    y = target[used]
    if used.sum() < 10 * len(names):
        raise FitError("log: the joint hardly moves; excite it (gaintune excite)")
    lower = [1e-3 if n == "inertia_scale" else 0.0 for n in names]
    solution = lsq_linear(x, y, bounds=(lower, np.inf))
    theta = solution.x
    residual = y - x @ theta
    ss_res = float(residual @ residual)
    torque = applied[used]  # the torque as the regression sees it
    r_squared = r_squared_of(ss_res, torque)
    if not r_squared >= MIN_R_SQUARED:
        raise FitError(
            f"fit: did not converge: the fitted model explains R^2 = {r_squared:.3g} < "
            f"{MIN_R_SQUARED} of the torque; check the base scenario, or fit more parameters"
        )
    fitted = _intervals(names, theta, x, ss_res)
    values = {**known, **{n: float(v) for n, v in zip(names, theta, strict=True)}}
    fitted_scenario = _with_values(base, values)
    predicted = np.full(log.samples, np.nan)
    predicted[used] = torque - residual
    rms = math.sqrt(ss_res / y.size)
    record = Calibration(
        log=log.path,
        samples=log.samples,
        matched="torque",
        rms_residual_nm=rms,
        r_squared=r_squared,
        fitted=fitted,
    )
    calibrated = calibrated_scenario(base, fitted_scenario, fitted, record)
    return TorqueFit(
        scenario=calibrated,
        fitted=fitted,
        rms_residual_nm=rms,
        r_squared=r_squared,
        predicted_nm=predicted,
        log=log,
        samples_used=int(used.sum()),
    )


def _fitted_names(base: Scenario, fit: Sequence[str]) -> list[str]:
    """The parameters to fit, in TORQUE_PARAMETERS' order; one a torque log cannot
    determine, or an unknown one, is refused naming it."""
    if base.mode != "joint":
        raise FitError("mode: identification fits one joint (mode: joint)")
    for name in fit:
        if name in ("delay", "actuator"):
            raise FitError(
                f"--fit {name}: a torque log cannot determine it (it acts on the command, "
                "and the log holds the applied torque); fit it from a log of the reference r"
            )
        if name not in TORQUE_PARAMETERS:
            raise FitError(
                f"--fit: unknown parameter {name!r}; from a torque log: "
                f"{', '.join(TORQUE_PARAMETERS)}"
            )
    if not fit:
        raise FitError("--fit: name at least one parameter")
    return [n for n in TORQUE_PARAMETERS if n in fit]


def _intervals(
    names: list[str], theta: np.ndarray, x: np.ndarray, ss_res: float
) -> dict[str, FittedValue]:
    """The fitted values with 95 % intervals from the regressors' normal matrix (white
    residuals assumed); a log whose regressors are nearly collinear is refused."""
    xtx = x.T @ x
    if np.linalg.cond(xtx) > 1e14:
        raise FitError("fit: the log does not determine the parameters apart; excite more")
    sigma = np.sqrt(np.diag(np.linalg.inv(xtx)) * ss_res / max(x.shape[0] - len(names), 1))
    return {
        n: FittedValue(
            value=float(v),
            ci95_low=float(v - Z95 * s),
            ci95_high=float(v + Z95 * s),
            unit=TORQUE_PARAMETERS[n],
        )
        for n, v, s in zip(names, theta, sigma, strict=True)
    }


def _with_values(base: Scenario, values: dict[str, float]) -> Scenario:
    frame = base.payload.frame if base.payload is not None else "tool0"
    sc = with_friction(base, coulomb_nm=values["coulomb"], viscous_nm_s=values["viscous"])
    sc = sc.model_copy(update={"inertia_scale": values["inertia_scale"]})
    return with_payload_mass(sc, values["payload_mass"], frame)
