"""An independent model of the joint plant with the two-mass actuator of eq. (26) in it.

The oracle of `tests/test_discretisation.py` where the actuator rings: the drive of eq.
(26) rings at about 9 kHz with a damping ratio of about 1e-5, and in continuous time that
ripple breaks static friction within a control period (a link held by friction slips a
little every cycle) where its step average does not. `tests.continuous_plant` (scipy, an
event per stop and per breakaway) would need two events per ripple cycle, about 20 per
period: this oracle instead integrates the hybrid system with a fine fixed step, compiled
by numba, and `test_discretisation` shows that it has converged (halving its step does
not change the result) and that with the ideal actuator it agrees with scipy's.

Nothing here is the project's scheme:
- the actuator in closed form, from eq. (26) itself: T_L/T_E = g (b s + K)/(J_p s^2 + b s
  + K) is J_p w'' + b w' + K w = T_E, T_L = g (K w + b w'). With e = K w - T_E (its
  distance from the held command's equilibrium) and e' = K w', e'' + (b/J_p) e' + (K/J_p)
  e = 0 while the command is held, whose solution is the damped cosine; a new command
  moves e by the change and leaves e' as it was. T_L = g (T_E + e + (b/K) e').
- the link: D q'' = T_L(t) - G(q) - d1(t) - f_c1 sgn(q') - f_c2 q' (eq. (1), eq. (27)),
  classic RK4 at `substeps` steps per control period while the velocity keeps its sign;
  a velocity that changes sign within a step stops at the instant found by bisection
  on the length of that RK4 step; a stuck link (q' = 0) stays while |T_L - G - d1| <=
  f_c1 on the fine grid, and breaks away at the instant bisection finds on that
  (closed-form) function of time.
"""

from __future__ import annotations

import math
from typing import Any

import numba
import numpy as np

from gaintune.sim.actuators import DAMPING_NM_S, J_LOAD_KGM2, J_MOTOR_KGM2, STIFFNESS_NM
from gaintune.sim.scenario import Scenario
from tests.continuous_plant import SINE_HZ, TRIANGLE_HZ, ContinuousJoint, TorquePulse

SUBSTEPS = 2000  # RK4 steps per 1 ms control period: 0.5 us, about 220 per ripple cycle
BISECTIONS = 60


def drive_constants(kind: str) -> np.ndarray:
    """[gain g, sigma = b/(2 J_p), damped frequency, b/K, 1] of eq. (26); for the ideal
    actuator g = 1 and the last 0, which takes e out of T_L."""
    if kind == "ideal":
        return np.array([1.0, 0.0, 1.0, 0.0, 0.0])
    gain = J_LOAD_KGM2 / (J_LOAD_KGM2 + J_MOTOR_KGM2)
    j_p = J_MOTOR_KGM2 * J_LOAD_KGM2 / (J_LOAD_KGM2 + J_MOTOR_KGM2)
    sigma = DAMPING_NM_S / (2.0 * j_p)
    damped = math.sqrt(STIFFNESS_NM / j_p - sigma * sigma)
    return np.array([gain, sigma, damped, DAMPING_NM_S / STIFFNESS_NM, 1.0])


@numba.njit(cache=False)
def _ripple(e0: float, de0: float, drive: np.ndarray, tau: float) -> tuple[float, float]:
    """e and e' a time tau after (e0, e0') under a held command (the damped cosine)."""
    sigma, wd = drive[1], drive[2]
    fade, c, s = math.exp(-sigma * tau), math.cos(wd * tau), math.sin(wd * tau)
    e = fade * (e0 * c + (de0 + sigma * e0) / wd * s)
    de = fade * (de0 * c - (sigma * de0 + (wd * wd + sigma * sigma) * e0) / wd * s)
    return e, de


@numba.njit(cache=False)
def _gravity(q: float, grid: np.ndarray, table: np.ndarray) -> float:
    """The plant's table of one period (table[n] = table[0]) read linearly at q."""
    n = table.size - 1
    step = grid[1] - grid[0]
    period = n * step
    x = ((q - grid[0]) % period) / step
    i = min(int(x), n - 1)  # x >= 0: truncation is the floor
    frac = x - i
    return (1.0 - frac) * table[i] + frac * table[i + 1]


@numba.njit(cache=False)
def _external(t: float, ext: np.ndarray) -> float:
    """eq. (28): ext = [on, t0, t1, A0, A1, A2, sine Hz, triangle Hz]."""
    if ext[0] == 0.0 or t < ext[1]:
        return 0.0
    phase = ((t - ext[2]) * ext[7] + 0.25) % 1.0
    triangle = 1.0 - 4.0 * abs(phase - 0.5)
    return ext[3] * math.sin(2.0 * math.pi * ext[6] * (t - ext[1])) + ext[4] * triangle + ext[5]


# A period's constants, one tuple through the compiled functions: (t0, held command u, e
# and e' at t0, `drive_constants`, a held external torque, the gravity grid and table,
# eq. (28)'s parameters, inertia D, Coulomb f_c1, viscous f_c2).
Period = tuple[
    float, float, float, float, np.ndarray, float, np.ndarray, np.ndarray, np.ndarray,
    float, float, float,
]  # fmt: skip


@numba.njit(cache=False)
def _net(t: float, q: float, p: Period) -> float:
    """Every torque on the link but friction at t."""
    t0, u, e0, de0, drive, other = p[0], p[1], p[2], p[3], p[4], p[5]
    grid, table, ext = p[6], p[7], p[8]
    e, de = _ripple(e0, de0, drive, t - t0)
    link = drive[0] * (u + drive[4] * (e + drive[3] * de))
    return link - other - _gravity(q, grid, table) - _external(t, ext)


@numba.njit(cache=False)
def _accel(t: float, q: float, v: float, s: float, p: Period) -> float:
    """q'' sliding with friction direction s (eq. (27))."""
    return (_net(t, q, p) - p[10] * s - p[11] * v) / p[9]


@numba.njit(cache=False)
def _rk4(t: float, q: float, v: float, dt: float, s: float, p: Period) -> tuple[float, float]:
    """One classic RK4 step of dt sliding with friction direction s."""
    a1 = _accel(t, q, v, s, p)
    q2, v2 = q + 0.5 * dt * v, v + 0.5 * dt * a1
    a2 = _accel(t + 0.5 * dt, q2, v2, s, p)
    q3, v3 = q + 0.5 * dt * v2, v + 0.5 * dt * a2
    a3 = _accel(t + 0.5 * dt, q3, v3, s, p)
    q4, v4 = q + dt * v3, v + dt * a3
    a4 = _accel(t + dt, q4, v4, s, p)
    q_new = q + dt / 6.0 * (v + 2.0 * v2 + 2.0 * v3 + v4)
    return q_new, v + dt / 6.0 * (a1 + 2.0 * a2 + 2.0 * a3 + a4)


@numba.njit(cache=False)
def _next_point(t: float, t0: float, dt: float, substeps: int) -> int:
    """The index of the first point of the fine grid t0 + j dt after t (at most substeps)."""
    return min(int((t - t0) / dt) + 1, substeps)


@numba.njit(cache=False)
def _breakaway(t: float, q: float, dt: float, substeps: int, p: Period) -> float:
    """The first instant from t in the period at which a link stuck at q breaks away (the
    other torques exceed the Coulomb level; bisection within the fine grid's interval
    where they first do), or -1."""
    t0, t_end, coulomb = p[0], p[0] + substeps * dt, p[10]
    if abs(_net(t, q, p)) > coulomb:
        return t
    a = t
    j = _next_point(t, t0, dt, substeps)
    while j <= substeps:
        b = t0 + j * dt if j < substeps else t_end
        j += 1
        if b <= a:
            continue
        if abs(_net(b, q, p)) > coulomb:
            lo, hi = a, b
            for _ in range(BISECTIONS):
                mid = 0.5 * (lo + hi)
                if abs(_net(mid, q, p)) > coulomb:
                    hi = mid
                else:
                    lo = mid
            return hi
        a = b
    return -1.0


@numba.njit(cache=False)
def _slide(
    t: float, q: float, v: float, s: float, dt: float, substeps: int, p: Period
) -> tuple[float, float, float]:
    """Slide with friction direction s from t until the velocity changes sign (it stops
    there: the length of the RK4 step to it by bisection) or the period ends: (t, q, v)."""
    t0, t_end = p[0], p[0] + substeps * dt
    while t < t_end:
        j = _next_point(t, t0, dt, substeps)
        b = t0 + j * dt if j < substeps else t_end
        if b <= t:  # t on a grid point, rounded
            b = t0 + (j + 1) * dt if j + 1 < substeps else t_end
        step = b - t
        q1, v1 = _rk4(t, q, v, step, s, p)
        if v1 * s < 0.0:
            lo, hi = 0.0, step
            for _ in range(BISECTIONS):
                mid = 0.5 * (lo + hi)
                if _rk4(t, q, v, mid, s, p)[1] * s < 0.0:
                    hi = mid
                else:
                    lo = mid
            return t + lo, _rk4(t, q, v, lo, s, p)[0], 0.0
        t, q, v = b, q1, v1
    return t, q, v


@numba.njit(cache=False)
def advance(
    q: float, v: float, h: float, substeps: int, p: Period
) -> tuple[float, float, float, float, int]:
    """The link's (q, v) and the drive's (e, e') a control period h on from the period's
    start p[0] (p's e already moved by the command's change); and how often it stopped."""
    dt = h / substeps
    t, t_end = p[0], p[0] + h
    stops = 0
    while t < t_end:
        if v == 0.0:
            t = _breakaway(t, q, dt, substeps, p)
            if t < 0.0:
                break  # stuck to the period's end
            s = math.copysign(1.0, _net(t, q, p))
        else:
            s = math.copysign(1.0, v)
        t, q, v = _slide(t, q, v, s, dt, substeps, p)
        stops += int(v == 0.0)
    e, de = _ripple(p[2], p[3], p[4], h)
    return q, v, e, de, stops


class TwoMassPhysics:
    """A stand-in for `sim.arm.physics_step` (with `sim.arm.actuator_step` replaced by
    `passing_command`, so that what it receives is the command) that advances each
    sample's one moving joint and its drive by this module's model over the period:
    run in arm mode, the closed loop is the project's controller around the continuous
    joint and actuator. `stuck_periods` counts the periods that ended with the joint
    stuck; `stops` the instants at which it stopped."""

    def __init__(
        self, scenario: Scenario, pulse: TorquePulse | None = None, substeps: int = SUBSTEPS
    ) -> None:
        assert scenario.physics_substeps == 1
        self.joint = ContinuousJoint(scenario)
        self.drive = drive_constants(scenario.actuator)
        self.pulse = pulse
        self.substeps = substeps
        d = scenario.external_disturbance
        self.ext = (
            np.zeros(8)
            if d is None
            else np.array(
                [1.0, d.t0_s, d.t1_s, d.sine_nm, d.triangle_nm, d.offset_nm, SINE_HZ, TRIANGLE_HZ]
            )
        )
        self.state: np.ndarray | None = None  # (B, 3): e, e', the previous command
        self.stuck_periods = 0
        self.stops = 0

    def __call__(
        self,
        plant: Any,
        q: np.ndarray,
        v: np.ndarray,
        link_nm: np.ndarray,
        _ripple_nm: np.ndarray,
        *,
        drive: Any,
        i: int,
        h: float,
        accel: Any,
    ) -> tuple[np.ndarray, np.ndarray]:
        command = link_nm + plant.inputs.external_nm[:, i]  # the loop took d1 out: put it back
        if self.state is None or i == 0:
            self.state = np.zeros((q.shape[0], 3))  # the drive at rest, unloaded
        joint, t0 = self.joint, i * h
        loaded = joint.loaded(t0)
        other = 0.0 if self.pulse is None else self.pulse.at(t0)
        q, v = q.copy(), v.copy()
        for b in range(q.shape[0]):
            e, de, before = self.state[b]
            u = float(command[b, 0])
            e += before - u  # K w is continuous; e is its distance from the new command
            period = (
                t0, u, e, de, self.drive, other, joint.grid_rad, joint.tables_nm[loaded],
                self.ext, joint.inertia(t0), joint.coulomb_nm, joint.viscous_nm_s,
            )  # fmt: skip
            out = advance(float(q[b, 0]), float(v[b, 0]), h, self.substeps, period)
            q[b, 0], v[b, 0], e, de, stops = out
            self.state[b] = (e, de, u)
            self.stuck_periods += int(v[b, 0] == 0.0)
            self.stops += stops
        return q, v


def passing_command(act: Any, x1: Any, x2: Any, command: Any) -> tuple[Any, Any, Any, Any]:
    """`sim.actuators.actuator_step` for `TwoMassPhysics`: the command goes to the physics
    as it is (the oracle runs the drive itself)."""
    return command, command, x1, x2
