"""PID as ros2_control runs it: control_toolbox's `Pid::compute_command(error, error_dot,
dt)` (release 6.3.0, `control_toolbox/src/pid.cpp`), so that the gains tuned here mean
on the robot what they meant in the simulation.

Per call, with e = q_d - q and e' = q_d' - q'_meas as joint_trajectory_controller passes
them (the velocity error, unfiltered):

    cmd_unsat = p e + i_term + d e'          (i_term of the previous call)
    cmd = clamp(cmd_unsat, u_clamp_min, u_clamp_max)
    unless |e| <= error_deadband, i_term grows by
        none:                     dt i e
        conditional_integration:  dt i e, unless cmd saturated and e cmd_unsat > 0
        back_calculation:         dt (i e + (cmd - cmd_unsat) / tracking_time_constant)
                                  (nothing when i is 0)
    i_term = clamp(i_term, max(i_clamp_min, -u_clamp), min(i_clamp_max, u_clamp))

A zero tracking_time_constant takes control_toolbox's default, sqrt(d / i), or p / i
when d is 0. The command clamp u_clamp is the joint's command limit (the scenario's
torque limit), which `gaintune export --format ros2_control` writes as u_clamp_max/-min.
The integral clamp acts inside it: an i_clamp beyond the joint's limit is the limit, and
the export writes the clamp in effect, so that control_toolbox on the robot runs what
was simulated (with i_clamp within u_clamp the two laws are the same). There is no
friction feedforward: control_toolbox has none.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from gaintune.sim.controllers._base import ControllerSpec, Gain, GainError, Nominal, Sensed
from gaintune.sim.controllers._laws import jit_inline
from gaintune.sim.lanes import Layout

EPSILON = float(np.finfo(float).eps)  # control_toolbox's is_zero tolerance
STRATEGIES = ("none", "conditional_integration", "back_calculation")

GAINS = (
    Gain("p", 1.0, 1e5, 500.0, "Nm/rad", scale="log", doc="proportional gain"),
    # 0 switches the term off, as in joint_trajectory_controller's defaults (PD, P)
    Gain("i", 0.1, 1e6, 500.0, "Nm/(rad s)", scale="log", doc="integral gain", zero=True),
    Gain("d", 0.1, 1e4, 30.0, "Nm s/rad", scale="log", doc="derivative gain (on e')", zero=True),
    Gain("i_clamp_max", 0.0, 1e4, 30.0, "Nm", tune=False, doc="upper bound of i_term"),
    Gain("i_clamp_min", -1e4, 0.0, -30.0, "Nm", tune=False, doc="lower bound of i_term"),
    Gain(
        "antiwindup_strategy",
        0.0,
        2.0,
        1.0,
        "",
        tune=False,
        doc="0 none, 1 conditional_integration, 2 back_calculation",
    ),
    Gain(
        "tracking_time_constant",
        0.0,
        100.0,
        0.0,
        "s",
        tune=False,
        doc="back_calculation's time constant; 0: sqrt(d / i), or p / i when d is 0",
    ),
    Gain(
        "error_deadband",
        0.0,
        1.0,
        EPSILON,
        "rad",
        tune=False,
        doc="no integration while |e| is within it",
    ),
)
PARAMS = Layout(
    "ros2_pid params",
    ["p", "i", "d", "i_max", "i_min", "strategy", "inverse_tracking", "deadband"],
)
STATE = Layout("ros2_pid state", ["i_term"])
P, S = PARAMS.at, STATE.at


def tracking_time_constant(
    p: np.ndarray, i: np.ndarray, d: np.ndarray, given: np.ndarray
) -> np.ndarray:
    """control_toolbox's `set_gains` default for a zero tracking time constant."""
    zero = np.abs(given) <= EPSILON
    integrating = np.abs(i) > EPSILON
    with np.errstate(divide="ignore", invalid="ignore"):
        from_d = np.sqrt(d / i)
        from_p = p / i
    derivative = np.abs(d) > EPSILON
    default = np.where(derivative, from_d, from_p)
    return np.where(zero & integrating, default, given)


def prepare(gains: Mapping[str, np.ndarray], step_s: float) -> dict[str, np.ndarray]:
    strategy = gains["antiwindup_strategy"]
    if np.any(strategy != np.round(strategy)):
        raise GainError(
            "ros2_pid.antiwindup_strategy: use 0 (none), 1 (conditional_integration) "
            "or 2 (back_calculation)"
        )
    tracking = tracking_time_constant(
        gains["p"], gains["i"], gains["d"], gains["tracking_time_constant"]
    )
    with np.errstate(divide="ignore"):
        inverse = np.where(tracking > 0.0, 1.0 / tracking, 0.0)
    return {
        "p": gains["p"],
        "i": gains["i"],
        "d": gains["d"],
        "i_max": gains["i_clamp_max"],
        "i_min": gains["i_clamp_min"],
        "strategy": strategy,
        "inverse_tracking": inverse,
        "deadband": gains["error_deadband"],
    }


@jit_inline
def init(p: np.ndarray, s: np.ndarray, w: np.ndarray, c: int, b: int, y0: float) -> None:
    s[c, S.i_term + b] = 0.0


@jit_inline
def clamp(x: float, low: float, high: float) -> float:
    """std::clamp: low if x < low, else high if high < x, else x (the inner select
    first, so that `high` is read in every lane: not a masked load)."""
    below_high = high if high < x else x
    return low if x < low else below_high


@jit_inline
def clamp_in_effect(i_max: float, i_min: float, tau_max: float) -> tuple[float, float]:
    """(min(i_max, tau_max), max(i_min, -tau_max)), as selects in the order Python's
    min and max compare: numba's builtin min and max kept the lane loop from
    vectorising (ros2_pid's kernel at 0.51 of its reference loop, 0.75 with these)."""
    upper = tau_max if tau_max < i_max else i_max
    lower = -tau_max if -tau_max > i_min else i_min
    return upper, lower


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
    """Already running: i_term what the command holds beyond p e + d e', within the
    integral clamp in effect (`step`)."""
    error = x.r_rad - x.y_rad
    error_dot = x.rd_rad_s - x.v_rad_s
    i_term = command_nm - p[c, P.p + b] * error - p[c, P.d + b] * error_dot
    i_max, i_min = clamp_in_effect(p[c, P.i_max + b], p[c, P.i_min + b], m.tau_max_nm)
    s[c, S.i_term + b] = clamp(i_term, i_min, i_max)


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
    error = x.r_rad - x.y_rad
    error_dot = x.rd_rad_s - x.v_rad_s
    i_gain = p[c, P.i + b]
    i_term = s[c, S.i_term + b]
    cmd_unsat = p[c, P.p + b] * error + i_term + p[c, P.d + b] * error_dot
    cmd = clamp(cmd_unsat, -m.tau_max_nm, m.tau_max_nm)
    strategy = p[c, P.strategy + b]
    plain = h * i_gain * error
    back = h * (i_gain * error + p[c, P.inverse_tracking + b] * (cmd - cmd_unsat))
    saturated_outward = (abs(cmd_unsat - cmd) > 2.220446049250313e-16) & (error * cmd_unsat > 0.0)
    # selects on values every lane computes, not branches: a branch's loads are masked
    # loads in the vectorised lane loop
    tracking = back if abs(i_gain) > 2.220446049250313e-16 else 0.0
    conditional = 0.0 if saturated_outward else plain
    grow = tracking if strategy == 2.0 else (conditional if strategy == 1.0 else plain)
    grow = 0.0 if abs(error) <= p[c, P.deadband + b] else grow
    i_term = i_term + grow
    # the integral clamp in effect lies inside the command limit (an i_term past it only
    # winds up beyond what the joint can apply): the clamp the export writes
    i_max, i_min = clamp_in_effect(p[c, P.i_max + b], p[c, P.i_min + b], m.tau_max_nm)
    s[c, S.i_term + b] = clamp(i_term, i_min, i_max)
    return cmd


SPEC = ControllerSpec(
    "ros2_pid",
    "PID (ros2_control)",
    GAINS,
    PARAMS,
    STATE,
    prepare=prepare,
    init=init,
    step=step,
    uses_observer_velocity=False,
    warm=warm,
    control_toolbox=True,
)
