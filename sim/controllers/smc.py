"""Conventional sliding mode control with the nominal model.

s = c e1 + e2, eq. (13); reaching law s' = -xi sgn(s) - k s, eq. (14);
tau = D0 (c e2 + q_d'' + xi sgn(s) + k s) + C0 q' + G0 + friction feedforward.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from sim.controllers._base import ControllerSpec, Gain
from sim.controllers._laws import friction_feedforward, jit_inline, saturate, switching

GAINS = (
    Gain("c", 0.1, 2000.0, 30.0, "1/s", "log", doc="sliding surface slope"),
    Gain("xi", 0.001, 1e4, 1.0, "rad/s^2", "log", doc="switching gain"),
    Gain("k", 0.1, 2000.0, 30.0, "1/s", "log", doc="proportional reaching gain"),
    Gain(
        "boundary_layer",
        0.0,
        100.0,
        0.0,
        "rad/s",
        tune=False,
        doc="0: sign function; > 0: saturation within this band",
    ),
)
C, XI, K, BL = range(4)


def prepare(gains: Mapping[str, np.ndarray], step_s: float) -> np.ndarray:
    return np.stack([gains["c"], gains["xi"], gains["k"], gains["boundary_layer"]], axis=1)


def state_size(params: np.ndarray) -> int:
    return 1


@jit_inline
def init(p: np.ndarray, s: np.ndarray, y0: float) -> None:
    s[0] = 0.0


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
    e2 = rd - v
    sliding = p[C] * e1 + e2
    accel = p[C] * e2 + rdd + p[XI] * switching(sliding, p[BL]) + p[K] * sliding
    tau = inertia0 * accel + tau_model + friction_feedforward(v, ff_c1, ff_c2)
    return saturate(tau, tau_max)


SPEC = ControllerSpec(
    "smc",
    "SMC",
    GAINS,
    prepare,
    state_size,
    init,
    step,
    uses_observer_velocity=False,
    uses_model=True,
)
