"""An independent continuous-time model of the joint plant, integrated by scipy.

The oracle of the discretisation tests: the same rigid body (the scenario's D before and
after the payload, its gravity table read by `np.interp`), eq. (27)'s friction as a
hybrid system (slip with a fixed friction direction until the velocity reaches zero,
stick while the other torques stay within the Coulomb level, found by root finding), the
external disturbance of eq. (28) as the continuous function of time, and the torque the
kernel's controller commanded, held over each control period (zero-order hold, after
the command delay, times the actuator's gain error). Only an ideal actuator: the two-mass
one is a linear system that `sim.actuators` discretises exactly.

Fed the commands a closed-loop run recorded, it says where the continuous joint would
have been at each control instant; the difference from the recorded angles is the
discretisation's error alone (the controller sees no difference: the commands are the
kernel's). A `TorquePulse` adds an external torque that stops again (a knock, a push
released), which eq. (28)'s d1, once on, never does.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from gaintune.sim.plant import joint_plant_of
from gaintune.sim.scenario import Scenario

RTOL, ATOL = 1e-12, 1e-14
SINE_HZ, TRIANGLE_HZ = 4.0, 0.25  # eq. (28)'s, as `sim.signals.external_disturbance` has them
STICK_SAMPLES = 16  # points at which a stuck joint's breakaway is looked for per period


class ContinuousJoint:
    """The scenario's joint as a continuous system: its inertia, gravity (the plant's
    table, read by `np.interp`) and external torque (eq. (28), a function of time)."""

    def __init__(self, scenario: Scenario) -> None:
        self.scenario = scenario
        self.plant = plant = joint_plant_of(scenario.replace(mode="joint", joints=None))
        # one period of the table and its first point again a period on: np.interp's own
        # `period` sorts the grid at every call
        n = plant.nominal_gravity_nm.size
        self.start_rad, self.period_rad = plant.gravity_start_rad, n * plant.gravity_step_rad
        self.grid_rad = self.start_rad + plant.gravity_step_rad * np.arange(n + 1)
        self.tables_nm = np.concatenate([plant.gravity_nm, plant.gravity_nm[:, :1]], axis=1)
        self.coulomb_nm = float(plant.inputs.coulomb_nm[0])
        self.viscous_nm_s = float(plant.inputs.viscous_nm_s[0])

    def loaded(self, t_s: float) -> int:
        sc = self.scenario
        return int(sc.payload is not None and t_s >= sc.payload.t_s - 1e-12)

    def inertia(self, t_s: float) -> float:
        return float(self.plant.inertia_kgm2[self.loaded(t_s)])

    def gravity_nm(self, q_rad: float, t_s: float) -> float:
        wrapped = self.start_rad + (q_rad - self.start_rad) % self.period_rad
        return float(np.interp(wrapped, self.grid_rad, self.tables_nm[self.loaded(t_s)]))

    def external_nm(self, t_s: float) -> float:
        d = self.scenario.external_disturbance
        if d is None or t_s < d.t0_s:
            return 0.0
        phase = ((t_s - d.t1_s) * TRIANGLE_HZ + 0.25) % 1.0  # 0 at t1, peak 1 a quarter on
        triangle = 1.0 - 4.0 * abs(phase - 0.5)
        sine = math.sin(2.0 * math.pi * SINE_HZ * (t_s - d.t0_s))
        return d.sine_nm * sine + d.triangle_nm * triangle + d.offset_nm

    def net_nm(self, t_s: float, q_rad: float, torque_nm: float) -> float:
        """What acts on the link but friction."""
        return torque_nm - self.gravity_nm(q_rad, t_s) - self.external_nm(t_s)


def _slip(
    joint: ContinuousJoint, t0: float, t1: float, q: float, v: float, s: float, torque: float
) -> tuple[float, float, float]:
    """Slip with friction direction s from t0 until t1 or until the velocity reaches zero:
    (t, q, v) where it stopped."""
    coulomb, viscous, inertia = joint.coulomb_nm, joint.viscous_nm_s, joint.inertia(t0)

    def rhs(t: float, x: np.ndarray) -> list[float]:
        net = joint.net_nm(t, x[0], torque)
        return [x[1], (net - coulomb * s - viscous * x[1]) / inertia]

    def stopped(t: float, x: np.ndarray) -> float:
        return float(x[1])

    stopped.terminal = True  # type: ignore[attr-defined]
    stopped.direction = -s  # type: ignore[attr-defined]
    out = solve_ivp(rhs, (t0, t1), [q, v], method="DOP853", rtol=RTOL, atol=ATOL, events=stopped)
    if out.t_events[0].size:
        q_stop = float(out.y_events[0][0][0])
        return float(out.t_events[0][0]), q_stop, 0.0
    return t1, float(out.y[0, -1]), float(out.y[1, -1])


def _breakaway(
    joint: ContinuousJoint, t0: float, t1: float, q: float, torque: float
) -> float | None:
    """The first instant in [t0, t1] at which the stuck joint's other torques exceed the
    Coulomb level, or None."""
    coulomb = joint.coulomb_nm

    def excess(t: float) -> float:
        return abs(joint.net_nm(t, q, torque)) - coulomb

    if excess(t0) > 0:
        return t0
    times = np.linspace(t0, t1, STICK_SAMPLES + 1)
    for a, b in itertools.pairwise(times):
        if excess(b) > 0:
            return float(brentq(excess, a, b, xtol=1e-15))
    return None


def _period(
    joint: ContinuousJoint, t0: float, t1: float, q: float, v: float, torque: float
) -> tuple[float, float]:
    """The joint's (q, v) at t1 from (q, v) at t0 under a held torque."""
    t = t0
    while t < t1:
        if v == 0.0:
            start = _breakaway(joint, t, t1, q, torque)
            if start is None:
                return q, 0.0
            t, s = start, float(np.sign(joint.net_nm(start, q, torque)))
        else:
            s = float(np.sign(v))
        t, q, v = _slip(joint, t, t1, q, v, s, torque)
    return q, v


@dataclass(frozen=True)
class TorquePulse:
    """An external torque (Nm) on the joint over the control periods that start in
    [start_s, end_s): a knock, or a push released at end_s. Subtracted from the applied
    torque as d1 is, and held over whole periods as the command is, so that no
    integration crosses its edges."""

    torque_nm: float
    start_s: float
    end_s: float

    def at(self, t_s: float) -> float:
        on = self.start_s - 1e-12 <= t_s < self.end_s - 1e-12
        return self.torque_nm if on else 0.0


class ContinuousPhysics:
    """A stand-in for `sim.arm.physics_step` that advances each sample's one moving joint
    by the continuous system over the step (the arm loop at one physics step per control
    period): run in arm mode, the closed loop is the project's controller around the
    continuous joint, knocked by `pulse` if given. `stuck_periods` counts the periods that
    ended with a joint stuck."""

    def __init__(self, scenario: Scenario, pulse: TorquePulse | None = None) -> None:
        assert scenario.actuator == "ideal" and scenario.physics_substeps == 1
        self.joint = ContinuousJoint(scenario)
        self.pulse = pulse
        self.stuck_periods = 0

    def __call__(
        self,
        plant: Any,
        q: np.ndarray,
        v: np.ndarray,
        link_nm: np.ndarray,
        _ripple_nm: np.ndarray,  # none: the actuator is ideal
        *,
        drive: Any,
        i: int,
        h: float,
        accel: Any,  # pinocchio's scratch, unused
    ) -> tuple[np.ndarray, np.ndarray]:
        torque = link_nm + plant.inputs.external_nm[:, i]  # the loop took d1 out: put it back
        if self.pulse is not None:
            torque = torque - self.pulse.at(i * h)
        q, v = q.copy(), v.copy()
        for b in range(q.shape[0]):
            start = (q[b, 0], v[b, 0])
            q[b, 0], v[b, 0] = _period(self.joint, i * h, (i + 1) * h, *start, torque[b, 0])
            self.stuck_periods += int(v[b, 0] == 0.0)
        return q, v
