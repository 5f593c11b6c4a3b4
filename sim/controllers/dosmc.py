"""DOSMC, the paper's controller (section 3): TD + GPIO + regularised sliding mode law.

- Tracking differentiator, eq. (3)-(4): the TD's states are the smoothed reference
  position and velocity, its fhan output the acceleration reference (the printed third
  line of eq. (3) is dimensionally inconsistent; this is the standard form).
- GPIO, eq. (8) with m = 1: four states, beta = (4 wo, 6 wo^2, 4 wo^3, wo^4) from
  (s + wo)^4, eq. (12). z3 estimates the total disturbance f_ob of eq. (5), z4 its rate.
- Law, eq. (15) with its "c1 e1" read as c1 e2 (see eq. (21)):
  tau = D (c1 e2 + q_d'' + xi sgn(s) + k s) + C0 q' + G0 - D f(z4) z3 + f_c.
- Regularisation, eq. (18)-(20): phi = exp(-z4^2/sigma^2), gamma(t) = 1 - exp(-a (t - t_f))
  after t_f; f is the mean of gamma phi over the last t_f seconds (eq. (20) as printed
  integrates from 0 and grows without bound), so 0 <= f <= 1.
- Bound term, eq. (16)-(17): f_c' = D((zeta1 sigma3 + zeta2 f_u) sgn(s) - zeta3 f_l),
  zeta1 = exp(-t/tau_z), zeta2 = zeta3 = 1 before t_zeta and 0 after (off by default).
The GPIO sees the saturated torque minus the model and friction feedforward it added; it
is a current discrete observer (see `observer_coefficients`), corrected with y(k) before
the law uses it.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np

from sim.controllers._base import ControllerSpec, Gain
from sim.controllers._laws import (
    fhan,
    friction_feedforward,
    jit_inline,
    observer_coefficients,
    observer_correct,
    observer_predict,
    saturate,
    switching,
)

GAINS = (
    Gain("c1", 0.1, 2000.0, 30.0, "1/s", "log", doc="sliding surface slope, eq. (13)"),
    Gain("xi", 0.001, 1e4, 1.0, "rad/s^2", "log", doc="switching gain, eq. (14)"),
    Gain("k", 0.1, 2000.0, 30.0, "1/s", "log", doc="proportional reaching gain, eq. (14)"),
    Gain(
        "wo",
        5.0,
        3000.0,
        200.0,
        "rad/s",
        "log",
        doc="GPIO bandwidth; the paper's first GPIO gain 800 = 4 wo",
    ),
    Gain("td_r0", 1.0, 1e5, 100.0, "rad/s^2", "log", doc="TD speed factor r0, eq. (3)"),
    Gain(
        "td_h0_s",
        1e-4,
        0.1,
        0.001,
        "s",
        "log",
        tune=False,
        doc="TD filter factor h0; eq. (3) passes the control period h (1 ms at 1 kHz)",
    ),
    Gain("td_damping", 0.05, 10.0, 1.0, "", tune=False, doc="TD damping factor c"),
    Gain(
        "sigma_z4",
        1e-3,
        1e9,
        1e4,
        "rad/s^3",
        "log",
        tune=False,
        doc="compensation variance sigma, eq. (18)",
    ),
    Gain(
        "rate_a",
        0.01,
        1e4,
        100.0,
        "1/s",
        "log",
        tune=False,
        doc="disturbance evolution rate a, eq. (19)",
    ),
    Gain(
        "window_s",
        1e-3,
        1.0,
        0.05,
        "s",
        "log",
        tune=False,
        doc="weighting time length t_f, eq. (19)-(20)",
    ),
    Gain(
        "boundary_layer",
        0.0,
        100.0,
        0.0,
        "rad/s",
        tune=False,
        doc="0: sign function; > 0: saturation within this band",
    ),
    Gain("bound_sigma3", 0.0, 1e4, 0.0, "rad/s^2", tune=False, doc="sigma3, eq. (16)"),
    Gain("bound_fu", 0.0, 1e4, 0.0, "rad/s^2", tune=False, doc="f_u, eq. (16)"),
    Gain("bound_fl", -1e4, 1e4, 0.0, "rad/s^2", tune=False, doc="f_l, eq. (16)"),
    Gain("bound_decay_s", 1e-4, 1e3, 1.0, "s", "log", tune=False, doc="tau_z of zeta1"),
    Gain("bound_until_s", 0.0, 1e3, 0.0, "s", tune=False, doc="t_zeta of zeta2, zeta3"),
)
(C1, XI, K, R0, H0, TDC, SIGMA, RATE, TF, BL, SIGMA3, FU, FL, TAUZ, TZETA, WINDOW, OBS) = range(17)
# state: GPIO z1..z4, TD position and velocity, window sum and index, window buffer
Z3, Z4, TD_POS, TD_VEL, WSUM, WIDX, WBUF = 2, 3, 4, 5, 6, 7, 8


def window_steps(window_s: np.ndarray, step_s: float) -> np.ndarray:
    return np.maximum(1, np.rint(np.asarray(window_s) / step_s)).astype(float)


def prepare(gains: Mapping[str, np.ndarray], step_s: float) -> np.ndarray:
    columns = [
        gains[name]
        for name in (
            "c1",
            "xi",
            "k",
            "td_r0",
            "td_h0_s",
            "td_damping",
            "sigma_z4",
            "rate_a",
            "window_s",
            "boundary_layer",
            "bound_sigma3",
            "bound_fu",
            "bound_fl",
            "bound_decay_s",
            "bound_until_s",
        )
    ]
    columns.append(window_steps(gains["window_s"], step_s))
    observer = observer_coefficients(gains["wo"], 4, step_s)
    return np.column_stack([*columns, observer])


def state_size(params: np.ndarray) -> int:
    return WBUF + int(params[:, WINDOW].max())


@jit_inline
def init(p: np.ndarray, s: np.ndarray, y0: float) -> None:
    s[:] = 0.0
    s[0] = y0
    s[TD_POS] = y0


@jit_inline
def regularisation(p: np.ndarray, s: np.ndarray, t: float) -> float:
    """f(z4) of eq. (18)-(20): running mean of gamma(t - t_f) phi(z4) over t_f seconds."""
    phi = math.exp(-(s[Z4] * s[Z4]) / (p[SIGMA] * p[SIGMA]))
    gamma = 0.0 if t < p[TF] else 1.0 - math.exp(-p[RATE] * (t - p[TF]))
    slot = WBUF + int(s[WIDX])
    sample = gamma * phi
    s[WSUM] += sample - s[slot]
    s[slot] = sample
    s[WIDX] = (s[WIDX] + 1.0) % p[WINDOW]
    return min(1.0, max(0.0, s[WSUM] / p[WINDOW]))


@jit_inline
def step(
    p: np.ndarray,
    s: np.ndarray,
    t: float,
    h: float,
    y: float,
    v: float,
    r: float,
    rd: float,
    rdd: float,
    inertia0: float,
    tau_model: float,
    ff_c1: float,
    ff_c2: float,
    tau_max: float,
) -> float:
    # TD, eq. (3)-(4): smoothed reference, its rate and acceleration. The law uses the
    # states just updated with r(t), as eq. (3) writes them; the previous ones lag r by h.
    qdd = fhan(s[TD_POS] - r, p[TDC] * s[TD_VEL], p[R0], p[H0])
    s[TD_POS] += h * s[TD_VEL]
    s[TD_VEL] += h * qdd
    qd, qd_dot = s[TD_POS], s[TD_VEL]
    observer_correct(s, p, OBS, 4, y)  # z(k|k): the GPIO corrected with y(k)

    e1 = qd - y
    e2 = qd_dot - s[1]
    sliding = p[C1] * e1 + e2  # eq. (13)
    sw = switching(sliding, p[BL])
    f = regularisation(p, s, t)
    zeta1 = math.exp(-t / p[TAUZ])
    zeta23 = 1.0 if t < p[TZETA] else 0.0
    bound = inertia0 * ((zeta1 * p[SIGMA3] + zeta23 * p[FU]) * sw - zeta23 * p[FL])  # (17)
    feedforward = friction_feedforward(s[1], ff_c1, ff_c2)
    accel = p[C1] * e2 + qdd + p[XI] * sw + p[K] * sliding  # eq. (15)
    tau = inertia0 * (accel - f * s[Z3]) + tau_model + bound + feedforward
    tau = saturate(tau, tau_max)
    observer_predict(s, p, OBS, 4, (tau - tau_model - feedforward) / inertia0)
    return tau


SPEC = ControllerSpec(
    "dosmc",
    "DOSMC",
    GAINS,
    prepare,
    state_size,
    init,
    step,
    uses_observer_velocity=True,
    uses_model=True,
)
