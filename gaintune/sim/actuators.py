"""Actuators between the controller's torque command T_E and the link torque T_L.

`two_mass` is the motor/driver model of eq. (26). Its resonance is near 9 kHz with a
damping ratio of about 1.4e-5, so it is discretised exactly (zero-order hold) and the link
is fed two weightings of its torque over the physics step: the average, which is what
the link's velocity integrates, and the average weighted by the time left in the step,
2/h^2 times the integral of (h - s) T_L(s), which is what its angle integrates. The state
is augmented with the output's integral and double integral to get both exactly: the
9 kHz ripple inside a step moves the angle by up to about 5e-7 rad a step, which the
plain average would leave as an error (`sim.physics.link_step` takes both).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import numpy as np
from scipy.linalg import expm

from gaintune.sim.errors import InputError

# Paper, section 4: motor and load inertia (kg m^2), transmission damping and stiffness.
J_MOTOR_KGM2 = 1.88e-3
J_LOAD_KGM2 = 3.13e-3
DAMPING_NM_S = 1.88e-3
STIFFNESS_NM = 3.78e6


@dataclass(frozen=True, kw_only=True)
class ActuatorCoefficients:
    """One physics step: x+ = A x + B u, step-average output = C x + D u (x has 2 states),
    and the output weighted by the time left in the step = C_q x + D_q u."""

    A: np.ndarray  # (2, 2)
    B: np.ndarray  # (2,)
    C: np.ndarray  # (2,)
    D: float
    C_q: np.ndarray  # (2,)
    D_q: float
    # The ripple: g / w and g / w^2 of eq. (26) (g its DC gain, w its resonance), which
    # turn the states' distance from the held command's equilibrium into the ripple's
    # amplitude and the velocity it gives the link (`drive_ripple`); 0 for the ideal one.
    swing_s: float = 0.0
    velocity_s2: float = 0.0

    @property
    def rings(self) -> bool:
        """Whether the drive rings (the two-mass one does; the ideal one has no state)."""
        return self.velocity_s2 != 0.0

    @property
    def resonance_rad_s(self) -> float:
        """w of eq. (26), where the drive rings."""
        return self.swing_s / self.velocity_s2

    def packed(self) -> np.ndarray:
        """[A00, A01, A10, A11, B0, B1, C0, C1, D, Cq0, Cq1, Dq, g/w, g/w^2, w] for the
        compiled kernel (w 0 for a drive that does not ring: no division per step)."""
        ripple = [self.swing_s, self.velocity_s2, self.resonance_rad_s if self.rings else 0.0]
        return np.concatenate(
            [self.A.ravel(), self.B, self.C, [self.D], self.C_q, [self.D_q], ripple]
        )

    @property
    def dc_gain(self) -> float:
        """Link torque per unit of a held command at steady state (0.625 for eq. (26))."""
        return dc_gain(self.packed())


def dc_gain(packed: np.ndarray) -> float:
    """The steady-state gain of a packed actuator: C (I - A)^-1 B + D."""
    a = packed
    A = np.array([[a[0], a[1]], [a[2], a[3]]])
    B = np.array([a[4], a[5]])
    C = np.array([a[6], a[7]])
    return float(C @ np.linalg.solve(np.eye(2) - A, B) + a[8])


def ideal() -> ActuatorCoefficients:
    """T_L = T_E."""
    return ActuatorCoefficients(
        A=np.zeros((2, 2)), B=np.zeros(2), C=np.zeros(2), D=1.0, C_q=np.zeros(2), D_q=1.0
    )


def two_mass_state_space(
    j_motor: float = J_MOTOR_KGM2,
    j_load: float = J_LOAD_KGM2,
    damping: float = DAMPING_NM_S,
    stiffness: float = STIFFNESS_NM,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Controllable canonical form of eq. (26), scaled so that x1 is in Nm.

    T_L/T_E = g (b s + K)/(J_p s^2 + b s + K), g = J_L/(J_L + J_M), J_p = J_M J_L/(J_L + J_M).
    With x1 = K w, x2 = K w' for w'' = (u - K w - b w')/J_p: T_L = g (x1 + (b/K) x2).
    """
    gain = j_load / (j_load + j_motor)
    j_p = j_motor * j_load / (j_load + j_motor)
    A = np.array([[0.0, 1.0], [-stiffness / j_p, -damping / j_p]])
    B = np.array([0.0, stiffness / j_p])
    C = gain * np.array([1.0, damping / stiffness])
    return A, B, C


def two_mass(step_s: float) -> ActuatorCoefficients:
    """Exact ZOH discretisation of eq. (26) with the step-averaged and the time-weighted
    outputs."""
    A, B, C = two_mass_state_space()
    # Augmented continuous system [x; w1; w2; u], w1' = C x, w2' = w1 (u held): after a
    # step from w1 = w2 = 0, w1 is the output's integral and w2 the integral of (h - s)
    # times the output
    M = np.zeros((5, 5))
    M[:2, :2] = A
    M[:2, 4] = B
    M[2, :2] = C
    M[3, 2] = 1.0
    E = expm(M * step_s)
    Ad, Bd = E[:2, :2], E[:2, 4]
    C_avg, D_avg = E[2, :2] / step_s, float(E[2, 4]) / step_s
    weight = 2.0 / step_s**2  # a held output gives w2 = h^2 / 2
    resonance = math.sqrt(-A[1, 0])  # sqrt(K / J_p)
    gain = C[0]
    return ActuatorCoefficients(
        A=Ad,
        B=Bd,
        C=C_avg,
        D=D_avg,
        C_q=weight * E[3, :2],
        D_q=weight * float(E[3, 4]),
        swing_s=gain / resonance,
        velocity_s2=gain / resonance**2,
    )


def actuator_step(act: Any, x1: Any, x2: Any, command: Any) -> tuple[Any, Any, Any, Any]:
    """One physics step of a packed actuator (`ActuatorCoefficients.packed`) under a held
    command: (step-averaged link torque, its time-weighted average, x1 after, x2 after).
    Floats in the compiled joint kernel, arrays of every joint of every sample in arm
    mode."""
    return (
        act[6] * x1 + act[7] * x2 + act[8] * command,
        act[9] * x1 + act[10] * x2 + act[11] * command,
        act[0] * x1 + act[1] * x2 + act[4] * command,
        act[2] * x1 + act[3] * x2 + act[5] * command,
    )


def drive_ripple(
    act: Any, command: Any, before: tuple[Any, Any], after: tuple[Any, Any]
) -> tuple[Any, Any, Any, Any, Any]:
    """What the drive's ringing does to the link over a physics step: (the ripple's
    amplitude in Nm; then, as D times link quantities, divide by the link's inertia D:
    the ripple's velocity amplitude U, the link's ripple velocity at the step's start
    and at its end, and its integral over the step).

    Under a held command the states ring about x = (command, 0) at the resonance w with
    a damping ratio of 1.4e-5: x1 - command = E cos(w t + phi) and x2 = x1', so the link
    torque's ripple is g E cos(w t + phi) (g (b/K) x2 is b w / K = 2.8e-5 of it). It
    swings a free link's velocity by g E sin(w t + phi) / (D w) = -g x2 / (D w^2), of
    amplitude g sqrt((x1 - command)^2 + (x2 / w)^2) / (D w), whose integral over the
    step is -g (x1_after - x1) / (D w^2). The ripple velocity -g x2 / (D w^2) is exact,
    damping included: its derivative is the link torque less g times the command, over
    D. The ideal actuator's are 0."""
    (x1, x2), (x1_after, x2_after) = before, after
    swing, velocity, resonance = act[12], act[13], act[14]
    offset = x1 - command
    amplitude = np.sqrt((swing * offset) ** 2 + (velocity * x2) ** 2)
    ripple_amplitude_nm = amplitude * resonance
    return (
        ripple_amplitude_nm,
        amplitude,
        -velocity * x2,
        -velocity * x2_after,
        -velocity * (x1_after - x1),
    )


ACTUATORS = {"ideal": lambda step_s: ideal(), "two_mass": two_mass}


@lru_cache(maxsize=64)
def actuator(name: str, step_s: float) -> ActuatorCoefficients:
    """The coefficients of one physics step of `step_s`, computed once per process for
    each step length (the caller must not change the arrays): an identification builds
    a plant per candidate, and the two-mass actuator's matrix exponential costs about
    0.1-0.3 ms a call (8 ms where scipy's BLAS kept two threads, `sim.runtime`)."""
    if name not in ACTUATORS:
        raise InputError(f"actuator: unknown actuator {name!r}; valid: {', '.join(ACTUATORS)}")
    return ACTUATORS[name](step_s)
