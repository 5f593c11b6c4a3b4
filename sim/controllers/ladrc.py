"""Linear ADRC (Gao 2003): third-order ESO and PD feedback on the estimated states.

ESO: beta = (3 wo, 3 wo^2, wo^3); u = (wc^2 (r - z1) + 2 wc (r' - z2) + r'' - z3) / b0.
b0 = b0_scale / D0, with D0 the nominal inertia (so the mismatch study scales it).
The ESO sees the saturated torque minus the friction feedforward it added; LADRC uses no
model terms (C0 = G0 = 0), so z3 absorbs gravity too. The ESO is a current discrete
observer: the law uses the estimate corrected with this step's measurement.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from sim.controllers._base import ControllerSpec, Gain
from sim.controllers._laws import (
    friction_feedforward,
    jit_inline,
    observer_coefficients,
    observer_correct,
    observer_predict,
    saturate,
)

GAINS = (
    Gain("wc", 0.5, 1000.0, 20.0, "rad/s", "log", doc="controller bandwidth"),
    Gain(
        "wo",
        5.0,
        5000.0,
        800.0 / 3.0,
        "rad/s",
        "log",
        doc="observer bandwidth; the paper's first ESO gain 800 = 3 wo",
    ),
    Gain("b0_scale", 0.05, 20.0, 1.0, "", "log", doc="b0 in units of the nominal 1/D0"),
)
WC, B0SCALE, OBS = 0, 1, 2


def prepare(gains: Mapping[str, np.ndarray], step_s: float) -> np.ndarray:
    observer = observer_coefficients(gains["wo"], 3, step_s)
    return np.column_stack([gains["wc"], gains["b0_scale"], observer])


def state_size(params: np.ndarray) -> int:
    return 3


@jit_inline
def init(p: np.ndarray, s: np.ndarray, y0: float) -> None:
    s[0] = y0
    s[1] = 0.0
    s[2] = 0.0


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
    observer_correct(s, p, OBS, 3, y)
    b0 = p[B0SCALE] / inertia0
    wc = p[WC]
    u0 = wc * wc * (r - s[0]) + 2.0 * wc * (rd - s[1]) + rdd
    feedforward = friction_feedforward(s[1], ff_c1, ff_c2)
    tau = saturate((u0 - s[2]) / b0 + feedforward, tau_max)
    observer_predict(s, p, OBS, 3, b0 * (tau - feedforward))
    return tau


SPEC = ControllerSpec(
    "ladrc", "LADRC", GAINS, prepare, state_size, init, step, uses_observer_velocity=True
)
