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

from gaintune.sim.controllers._base import ControllerSpec, Gain, Nominal, Sensed
from gaintune.sim.controllers._laws import (
    friction_feedforward,
    jit_inline,
    observer_coefficients,
    observer_correct,
    observer_predict,
    saturate,
)
from gaintune.sim.lanes import Layout

GAINS = (
    Gain("wc", 0.5, 1000.0, 20.0, "rad/s", scale="log", doc="controller bandwidth"),
    Gain(
        "wo",
        5.0,
        5000.0,
        800.0 / 3.0,
        "rad/s",
        scale="log",
        doc="observer bandwidth; the paper's first ESO gain 800 = 3 wo",
    ),
    Gain("b0_scale", 0.05, 20.0, 1.0, "", scale="log", doc="b0 in units of the nominal 1/D0"),
)
PARAMS = Layout("ladrc params", ["wc", "b0_scale", ("observer", 3 * 3 + 2 * 3)])
STATE = Layout("ladrc state", ["z1", "z2", "z3"])  # ESO: position, velocity, disturbance
P, S = PARAMS.at, STATE.at


def prepare(gains: Mapping[str, np.ndarray], step_s: float) -> dict[str, np.ndarray]:
    return {
        "wc": gains["wc"],
        "b0_scale": gains["b0_scale"],
        "observer": observer_coefficients(gains["wo"], 3, step_s),
    }


@jit_inline
def init(p: np.ndarray, s: np.ndarray, w: np.ndarray, c: int, b: int, y0: float) -> None:
    s[c, S.z1 + b] = y0
    s[c, S.z2 + b] = 0.0
    s[c, S.z3 + b] = 0.0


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
    """Already running: the ESO on the sensed angle and velocity, and its total
    disturbance z3 what makes the law give the command (a hold carries gravity in z3)."""
    b0 = p[c, P.b0_scale + b] / m.inertia_kgm2
    wc = p[c, P.wc + b]
    s[c, S.z1 + b] = x.y_rad
    s[c, S.z2 + b] = x.v_rad_s
    u0 = wc * wc * (x.r_rad - x.y_rad) + 2.0 * wc * (x.rd_rad_s - x.v_rad_s) + x.rdd_rad_s2
    feedforward = friction_feedforward(x.v_rad_s, m.ff_coulomb_nm, m.ff_viscous_nm_s)
    s[c, S.z3 + b] = u0 - b0 * (command_nm - feedforward)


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
    observer_correct(s, S.z1, p, P.observer, 3, x.y_rad, c, b)
    b0 = p[c, P.b0_scale + b] / m.inertia_kgm2
    wc = p[c, P.wc + b]
    z1, z2, z3 = s[c, S.z1 + b], s[c, S.z2 + b], s[c, S.z3 + b]
    u0 = wc * wc * (x.r_rad - z1) + 2.0 * wc * (x.rd_rad_s - z2) + x.rdd_rad_s2
    feedforward = friction_feedforward(z2, m.ff_coulomb_nm, m.ff_viscous_nm_s)
    tau = saturate((u0 - z3) / b0 + feedforward, m.tau_max_nm)
    observer_predict(s, S.z1, p, P.observer, 3, b0 * (tau - feedforward), c, b)
    return tau


SPEC = ControllerSpec(
    "ladrc",
    "LADRC",
    GAINS,
    PARAMS,
    STATE,
    prepare=prepare,
    init=init,
    step=step,
    uses_observer_velocity=True,
    warm=warm,
)
