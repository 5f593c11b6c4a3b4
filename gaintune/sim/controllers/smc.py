"""Conventional sliding mode control with the nominal model.

s = c e1 + e2, eq. (13); reaching law s' = -xi sgn(s) - k s, eq. (14);
tau = D0 (c e2 + q_d'' + xi sgn(s) + k s) + C0 q' + G0 + friction feedforward.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from gaintune.sim.controllers._base import ControllerSpec, Gain, Nominal, Sensed
from gaintune.sim.controllers._laws import friction_feedforward, jit_inline, saturate, switching
from gaintune.sim.lanes import Layout

GAINS = (
    Gain("c", 0.1, 2000.0, 30.0, "1/s", scale="log", doc="sliding surface slope"),
    Gain("xi", 0.001, 1e4, 1.0, "rad/s^2", scale="log", doc="switching gain"),
    Gain("k", 0.1, 2000.0, 30.0, "1/s", scale="log", doc="proportional reaching gain"),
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
PARAMS = Layout("smc params", ["c", "xi", "k", "boundary_layer"])
STATE = Layout("smc state", [])
P = PARAMS.at


def prepare(gains: Mapping[str, np.ndarray], step_s: float) -> dict[str, np.ndarray]:
    return {name: gains[name] for name in PARAMS.names}


@jit_inline
def init(p: np.ndarray, s: np.ndarray, w: np.ndarray, c: int, b: int, y0: float) -> None:
    pass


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
    """No state: a running SMC's command follows from what it senses."""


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
    slope = p[c, P.c + b]
    e1 = x.r_rad - x.y_rad
    e2 = x.rd_rad_s - x.v_rad_s
    sliding = slope * e1 + e2
    reaching = p[c, P.xi + b] * switching(sliding, p[c, P.boundary_layer + b])
    accel = slope * e2 + x.rdd_rad_s2 + reaching + p[c, P.k + b] * sliding
    feedforward = friction_feedforward(x.v_rad_s, m.ff_coulomb_nm, m.ff_viscous_nm_s)
    tau = m.inertia_kgm2 * accel + m.tau_model_nm + feedforward
    return saturate(tau, m.tau_max_nm)


SPEC = ControllerSpec(
    "smc",
    "SMC",
    GAINS,
    PARAMS,
    STATE,
    prepare=prepare,
    init=init,
    step=step,
    uses_observer_velocity=False,
    uses_model=True,
    warm=warm,
)
