"""Actuators between the controller's torque command T_E and the link torque T_L.

`two_mass` is the motor/driver model of eq. (26). Its resonance is near 9 kHz with a
damping ratio of about 1e-5, so it is discretised exactly (zero-order hold) and the link
is fed the torque averaged over the physics step: the state is augmented with the
integral of the output, whose increment over a step divided by the step is that average.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.linalg import expm

from gaintune.sim.errors import InputError

# Paper, section 4: motor and load inertia (kg m^2), transmission damping and stiffness.
J_MOTOR_KGM2 = 1.88e-3
J_LOAD_KGM2 = 3.13e-3
DAMPING_NM_S = 1.88e-3
STIFFNESS_NM = 3.78e6


@dataclass(frozen=True)
class ActuatorCoefficients:
    """One physics step: x+ = A x + B u, step-average output = C x + D u (x has 2 states)."""

    A: np.ndarray  # (2, 2)
    B: np.ndarray  # (2,)
    C: np.ndarray  # (2,)
    D: float

    def packed(self) -> np.ndarray:
        """[A00, A01, A10, A11, B0, B1, C0, C1, D] for the compiled kernel."""
        return np.concatenate([self.A.ravel(), self.B, self.C, [self.D]])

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
    return ActuatorCoefficients(np.zeros((2, 2)), np.zeros(2), np.zeros(2), 1.0)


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
    """Exact ZOH discretisation of eq. (26) with the step-averaged output."""
    A, B, C = two_mass_state_space()
    # Augmented continuous system [x; w], w' = C x: exp of [[A, B, 0], [C, 0, 0], 0].
    M = np.zeros((4, 4))
    M[:2, :2] = A
    M[:2, 3] = B
    M[2, :2] = C
    E = expm(M * step_s)
    Ad, Bd = E[:2, :2], E[:2, 3]
    C_avg, D_avg = E[2, :2] / step_s, float(E[2, 3]) / step_s
    return ActuatorCoefficients(Ad, Bd, C_avg, D_avg)


def actuator_step(act: Any, x1: Any, x2: Any, command: Any) -> tuple[Any, Any, Any]:
    """One physics step of a packed actuator (`ActuatorCoefficients.packed`) under a held
    command: (step-averaged link torque, x1 after, x2 after). Floats in the compiled joint
    kernel, arrays of every joint of every sample in arm mode."""
    link = act[6] * x1 + act[7] * x2 + act[8] * command
    return (
        link,
        act[0] * x1 + act[1] * x2 + act[4] * command,
        act[2] * x1 + act[3] * x2 + act[5] * command,
    )


ACTUATORS = {"ideal": lambda step_s: ideal(), "two_mass": two_mass}


def actuator(name: str, step_s: float) -> ActuatorCoefficients:
    if name not in ACTUATORS:
        raise InputError(f"actuator: unknown actuator {name!r}; valid: {', '.join(ACTUATORS)}")
    return ACTUATORS[name](step_s)
