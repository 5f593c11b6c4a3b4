"""PID with a filtered derivative on the measured velocity and integrator anti-windup.

tau = kp e1 + I + kd D + friction feedforward, saturated; e1 = q_d - q,
D = low-pass(q_d' - q'_meas) (first order, time constant T_f, backward Euler), and the
integral I = int ki e1 dt is clamped to +-i_clamp and frozen while the output saturates
in the direction the error pushes (conditional integration).
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from sim.controllers._base import ControllerSpec, Gain
from sim.controllers._laws import friction_feedforward, jit_inline, saturate, sign

GAINS = (
    Gain("kp", 1.0, 1e5, 300.0, "Nm/rad", "log", doc="proportional gain"),
    Gain("ki", 0.1, 1e6, 300.0, "Nm/(rad s)", "log", doc="integral gain"),
    Gain("kd", 0.1, 1e4, 25.0, "Nm s/rad", "log", doc="derivative gain"),
    Gain(
        "derivative_filter_s",
        0.0,
        0.1,
        0.002,
        "s",
        tune=False,
        doc="time constant of the derivative low-pass",
    ),
    Gain("i_clamp_nm", 0.0, 1e4, 30.0, "Nm", tune=False, doc="integral term bound"),
)
KP, KI, KD, ALPHA, ICLAMP = range(5)
INTEGRAL, DFILT = range(2)


def prepare(gains: Mapping[str, np.ndarray], step_s: float) -> np.ndarray:
    alpha = step_s / (gains["derivative_filter_s"] + step_s)
    return np.stack([gains["kp"], gains["ki"], gains["kd"], alpha, gains["i_clamp_nm"]], axis=1)


def state_size(params: np.ndarray) -> int:
    return 2


@jit_inline
def init(p: np.ndarray, s: np.ndarray, y0: float) -> None:
    s[INTEGRAL] = 0.0
    s[DFILT] = 0.0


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
    e1 = r - y
    s[DFILT] += p[ALPHA] * ((rd - v) - s[DFILT])
    feedforward = friction_feedforward(v, ff_c1, ff_c2)
    held = s[INTEGRAL]
    integral = saturate(held + p[KI] * e1 * h, p[ICLAMP])
    unsaturated = p[KP] * e1 + integral + p[KD] * s[DFILT] + feedforward
    if abs(unsaturated) > tau_max and sign(unsaturated) == sign(e1):
        integral = held  # anti-windup: do not integrate further into saturation
    s[INTEGRAL] = integral
    return saturate(p[KP] * e1 + integral + p[KD] * s[DFILT] + feedforward, tau_max)


SPEC = ControllerSpec(
    "pid", "PID", GAINS, prepare, state_size, init, step, uses_observer_velocity=False
)
