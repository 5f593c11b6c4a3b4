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

from gaintune.sim import vector_math
from gaintune.sim.controllers._base import ControllerSpec, Gain, Nominal, Sensed
from gaintune.sim.controllers._laws import (
    clip,
    fhan,
    friction_feedforward,
    jit_inline,
    observer_coefficients,
    observer_correct,
    observer_predict,
    saturate,
    switching,
)
from gaintune.sim.lanes import LANES, Layout

GAINS = (
    Gain("c1", 0.1, 2000.0, 30.0, "1/s", scale="log", doc="sliding surface slope, eq. (13)"),
    Gain("xi", 0.001, 1e4, 1.0, "rad/s^2", scale="log", doc="switching gain, eq. (14)"),
    Gain("k", 0.1, 2000.0, 30.0, "1/s", scale="log", doc="proportional reaching gain, eq. (14)"),
    Gain(
        "wo",
        5.0,
        3000.0,
        200.0,
        "rad/s",
        scale="log",
        doc="GPIO bandwidth; the paper's first GPIO gain 800 = 4 wo",
    ),
    Gain("td_r0", 1.0, 1e5, 100.0, "rad/s^2", scale="log", doc="TD speed factor r0, eq. (3)"),
    Gain(
        "td_h0_s",
        1e-4,
        0.1,
        0.001,
        "s",
        scale="log",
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
        scale="log",
        tune=False,
        doc="compensation variance sigma, eq. (18)",
    ),
    Gain(
        "rate_a",
        0.01,
        1e4,
        100.0,
        "1/s",
        scale="log",
        tune=False,
        doc="disturbance evolution rate a, eq. (19)",
    ),
    Gain(
        "window_s",
        1e-3,
        1.0,
        0.05,
        "s",
        scale="log",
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
    Gain("bound_decay_s", 1e-4, 1e3, 1.0, "s", scale="log", tune=False, doc="tau_z of zeta1"),
    Gain("bound_until_s", 0.0, 1e3, 0.0, "s", tune=False, doc="t_zeta of zeta2, zeta3"),
)
PARAMS = Layout(
    "dosmc params",
    [
        "c1",
        "xi",
        "k",
        "td_r0",
        "td_h0_s",
        "td_damping",
        "rate_a",
        "window_s",
        "boundary_layer",
        "bound_sigma3",
        "bound_fu",
        "bound_fl",
        "bound_decay_s",
        "bound_until_s",
        "window_steps",
        "per_window_step",
        "per_sigma_sq",  # 1 / sigma^2 of eq. (18): the law reads only this
        "lanes_share",
        ("observer", 4 * 4 + 2 * 4),
    ],
)
# GPIO z1..z4, TD position and velocity, the running sum of the window of eq. (20)
STATE = Layout("dosmc state", ["z1", "z2", "z3", "z4", "td_pos", "td_vel", "window_sum"])
P, S = PARAMS.at, STATE.at
# the parameters of gamma and zeta1 that `tick` computes once per chunk when they agree
SHARED = ("rate_a", "window_s", "bound_decay_s", "bound_sigma3")
STATE_ROWS = STATE.size


def window_steps(window_s: np.ndarray, step_s: float) -> np.ndarray:
    return np.maximum(1, np.rint(np.asarray(window_s) / step_s)).astype(float)


def prepare(gains: Mapping[str, np.ndarray], step_s: float) -> dict[str, np.ndarray]:
    columns = {name: gains[name] for name in PARAMS.names if name in gains}
    columns["window_steps"] = window_steps(gains["window_s"], step_s)
    columns["per_window_step"] = 1.0 / columns["window_steps"]
    columns["per_sigma_sq"] = 1.0 / np.asarray(gains["sigma_z4"], dtype=float) ** 2
    columns["lanes_share"] = np.zeros_like(columns["window_steps"])  # per chunk: sim.blocks
    columns["observer"] = observer_coefficients(gains["wo"], 4, step_s)
    return columns


def buffer_rows(params: Mapping[str, np.ndarray]) -> int:
    """The window of eq. (20): one row per control step of the longest t_f."""
    return int(np.max(params["window_steps"]))


# 1 - exp(-x) rounds to exactly 1.0 for x > 38: exp(-38) = 3.1e-17 is below half the
# spacing of doubles under 1.0 (2^-54 = 5.6e-17), so gamma needs no exp from then on
GAMMA_SATURATED = 38.0


@jit_inline
def weighting(rate: float, t_f: float, t: float) -> float:
    """gamma(t) of eq. (19): 0 before t_f, then 1 - exp(-a (t - t_f))."""
    x = rate * (t - t_f)
    if t < t_f:
        return 0.0
    return 1.0 if x > GAMMA_SATURATED else 1.0 - math.exp(-x)


@jit_inline
def tick(p: np.ndarray, c: int, k: int, t: float) -> tuple[bool, int, float, float]:
    """Per chunk and step: the window slot (every lane of a chunk has the same window
    length), and gamma of eq. (19) and zeta1 of eq. (17), computed once when every lane
    of the chunk has the same rate a, t_f, tau_z and sigma3 (`SHARED`, not tuned by
    default). zeta1 only scales sigma3, 0 by default: then any finite value gives the
    same torque, and its exp is skipped."""
    rate, t_f, decay = p[c, P.rate_a], p[c, P.window_s], p[c, P.bound_decay_s]
    zeta1 = math.exp(-t / decay) if p[c, P.bound_sigma3] != 0.0 else 1.0
    shared = p[c, P.lanes_share] > 0.0
    return shared, k % int(p[c, P.window_steps]), weighting(rate, t_f, t), zeta1


@jit_inline
def init(p: np.ndarray, s: np.ndarray, w: np.ndarray, c: int, b: int, y0: float) -> None:
    for row in range(STATE_ROWS):
        s[c, row * LANES + b] = 0.0
    s[c, S.z1 + b] = y0
    s[c, S.td_pos + b] = y0


@jit_inline
def regularisation(
    p: np.ndarray,
    s: np.ndarray,
    w: np.ndarray,
    c: int,
    b: int,
    slot: int,
    shared_gamma: float,
    shared_by_lanes: bool,
    t: float,
) -> float:
    """f(z4) of eq. (18)-(20): running mean of gamma(t - t_f) phi(z4) over t_f seconds."""
    t_f = p[c, P.window_s + b]
    z4 = s[c, S.z4 + b]
    phi = vector_math.exp(-(z4 * z4) * p[c, P.per_sigma_sq + b])  # 4 lanes per call (libmvec)
    # shared: computed once for the chunk by `tick`, from the same parameters
    gamma = shared_gamma if shared_by_lanes else weighting(p[c, P.rate_a + b], t_f, t)
    sample = gamma * phi
    # unsigned: numba then emits no negative-index wrap, which LLVM could not vectorise
    at = np.uint64(slot * LANES + b)
    s[c, S.window_sum + b] += sample - w[c, at]
    w[c, at] = sample
    return clip(s[c, S.window_sum + b] * p[c, P.per_window_step + b], 0.0, 1.0)


@jit_inline
def step(
    p: np.ndarray,
    s: np.ndarray,
    w: np.ndarray,
    c: int,
    b: int,
    shared: tuple[bool, int, float, float],
    shared_by_lanes: bool,
    t: float,
    h: float,
    x: Sensed,
    m: Nominal,
) -> float:
    c1, inertia = p[c, P.c1 + b], m.inertia_kgm2
    # TD, eq. (3)-(4): smoothed reference, its rate and acceleration. The law uses the
    # states just updated with r(t), as eq. (3) writes them; the previous ones lag r by h.
    td_pos, td_vel = s[c, S.td_pos + b], s[c, S.td_vel + b]
    qdd = fhan(
        td_pos - x.r_rad, p[c, P.td_damping + b] * td_vel, p[c, P.td_r0 + b], p[c, P.td_h0_s + b]
    )
    qd = td_pos + h * td_vel
    qd_dot = td_vel + h * qdd
    s[c, S.td_pos + b], s[c, S.td_vel + b] = qd, qd_dot
    observer_correct(s, S.z1, p, P.observer, 4, x.y_rad, c, b)  # z(k|k), corrected with y(k)

    z2 = s[c, S.z2 + b]
    e1 = qd - x.y_rad
    e2 = qd_dot - z2
    sliding = c1 * e1 + e2  # eq. (13)
    sw = switching(sliding, p[c, P.boundary_layer + b])
    slot, shared_gamma, shared_zeta1 = shared[1], shared[2], shared[3]
    f = regularisation(p, s, w, c, b, slot, shared_gamma, shared_by_lanes, t)
    # shared: computed once for the chunk by `tick`, from the same parameters
    zeta1 = shared_zeta1 if shared_by_lanes else math.exp(-t / p[c, P.bound_decay_s + b])
    zeta23 = 1.0 if t < p[c, P.bound_until_s + b] else 0.0
    bound_gain = zeta1 * p[c, P.bound_sigma3 + b] + zeta23 * p[c, P.bound_fu + b]
    bound = inertia * (bound_gain * sw - zeta23 * p[c, P.bound_fl + b])  # eq. (17)
    feedforward = friction_feedforward(z2, m.ff_coulomb_nm, m.ff_viscous_nm_s)
    accel = c1 * e2 + qdd + p[c, P.xi + b] * sw + p[c, P.k + b] * sliding  # eq. (15)
    tau = inertia * (accel - f * s[c, S.z3 + b]) + m.tau_model_nm + bound + feedforward
    tau = saturate(tau, m.tau_max_nm)
    u = (tau - m.tau_model_nm - feedforward) * (1.0 / inertia)
    observer_predict(s, S.z1, p, P.observer, 4, u, c, b)
    return tau


SPEC = ControllerSpec(
    "dosmc",
    "DOSMC",
    GAINS,
    PARAMS,
    STATE,
    prepare=prepare,
    init=init,
    step=step,
    uses_observer_velocity=True,
    uses_model=True,
    buffer_rows=buffer_rows,
    tick=tick,
    chunk_uniform="window_steps",
    lanes_share=SHARED,
)
