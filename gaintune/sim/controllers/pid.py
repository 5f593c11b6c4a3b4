"""PID with a filtered derivative on the measured velocity and integrator anti-windup.

tau = kp e1 + I + kd D + friction feedforward, saturated; e1 = q_d - q,
D = low-pass(q_d' - q'_meas) (first order, time constant T_f, backward Euler), and the
integral I = int ki e1 dt is clamped to +-i_clamp and frozen while the output saturates
in the direction the error pushes (conditional integration).
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from gaintune.sim.controllers._base import ControllerSpec, Gain, Nominal, Sensed
from gaintune.sim.controllers._laws import friction_feedforward, jit_inline, saturate, sign
from gaintune.sim.lanes import Layout

GAINS = (
    Gain("kp", 1.0, 1e5, 300.0, "Nm/rad", scale="log", doc="proportional gain"),
    Gain("ki", 0.1, 1e6, 300.0, "Nm/(rad s)", scale="log", doc="integral gain"),
    Gain("kd", 0.1, 1e4, 25.0, "Nm s/rad", scale="log", doc="derivative gain"),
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
PARAMS = Layout("pid params", ["kp", "ki", "kd", "alpha", "i_clamp_nm"])
STATE = Layout("pid state", ["integral", "derivative"])
P, S = PARAMS.at, STATE.at


def prepare(gains: Mapping[str, np.ndarray], step_s: float) -> dict[str, np.ndarray]:
    return {
        "kp": gains["kp"],
        "ki": gains["ki"],
        "kd": gains["kd"],
        "alpha": step_s / (gains["derivative_filter_s"] + step_s),  # backward-Euler low-pass
        "i_clamp_nm": gains["i_clamp_nm"],
    }


@jit_inline
def init(p: np.ndarray, s: np.ndarray, w: np.ndarray, c: int, b: int, y0: float) -> None:
    s[c, S.integral + b] = 0.0
    s[c, S.derivative + b] = 0.0


@jit_inline
def warm(
    p: np.ndarray,
    s: np.ndarray,
    w: np.ndarray,
    c: int,
    b: int,
    x: Sensed,
    m: Nominal,
    command_nm: float,
) -> None:
    """Already running: the derivative filter settled on the velocity error, and the
    integral what the command holds beyond the proportional, derivative and feedforward
    terms (within its clamp): a hold against gravity carries gravity in it."""
    derivative = x.rd_rad_s - x.v_rad_s
    s[c, S.derivative + b] = derivative
    feedforward = friction_feedforward(x.v_rad_s, m.ff_coulomb_nm, m.ff_viscous_nm_s)
    proportional = p[c, P.kp + b] * (x.r_rad - x.y_rad)
    rest = command_nm - proportional - p[c, P.kd + b] * derivative - feedforward
    s[c, S.integral + b] = saturate(rest, p[c, P.i_clamp_nm + b])


@jit_inline
def step(
    p: np.ndarray,
    s: np.ndarray,
    w: np.ndarray,
    c: int,
    b: int,
    shared: tuple[bool],
    shared_by_lanes: bool,
    t: float,
    h: float,
    x: Sensed,
    m: Nominal,
) -> float:
    kp, kd = p[c, P.kp + b], p[c, P.kd + b]
    e1 = x.r_rad - x.y_rad
    derivative = s[c, S.derivative + b]
    derivative += p[c, P.alpha + b] * ((x.rd_rad_s - x.v_rad_s) - derivative)
    s[c, S.derivative + b] = derivative
    feedforward = friction_feedforward(x.v_rad_s, m.ff_coulomb_nm, m.ff_viscous_nm_s)
    held = s[c, S.integral + b]
    integral = saturate(held + p[c, P.ki + b] * e1 * h, p[c, P.i_clamp_nm + b])
    unsaturated = kp * e1 + integral + kd * derivative + feedforward
    # anti-windup: do not integrate further into saturation
    winding = abs(unsaturated) > m.tau_max_nm and sign(unsaturated) == sign(e1)
    integral = held if winding else integral
    s[c, S.integral + b] = integral
    return saturate(kp * e1 + integral + kd * derivative + feedforward, m.tau_max_nm)


SPEC = ControllerSpec(
    "pid",
    "PID",
    GAINS,
    PARAMS,
    STATE,
    prepare=prepare,
    init=init,
    step=step,
    uses_observer_velocity=False,
    warm=warm,
)
