"""Building blocks shared by the controllers: compiled scalar laws and observer discretisation."""

from __future__ import annotations

import math
from math import comb

import numba as nb
import numpy as np

from gaintune.sim.lanes import LANES

# error_model="numpy": a division by zero gives inf or NaN (the run then fails as data)
# instead of a Python exception, whose check on every division stops LLVM vectorising.
# Not cached: numba inlines these into the kernels' IR, whose cache entries hold them
# (`sim.cache`); called from Python (tests) they compile in a fraction of a second.
jit_inline = nb.njit(nogil=True, inline="always", error_model="numpy")

# The laws below are written with selects (`a if cond else b`) rather than Python's
# min/max or integer `%`, which numba lowers to calls and branches that keep the loop
# over a chunk's lanes from vectorising.


@jit_inline
def sign(x: float) -> float:
    return 1.0 if x > 0.0 else (-1.0 if x < 0.0 else 0.0)


@jit_inline
def clip(x: float, low: float, high: float) -> float:
    above = x if x > low else low
    return above if above < high else high


@jit_inline
def switching(s: float, boundary_layer: float) -> float:
    """sgn(s), or the saturation s/phi inside a boundary layer phi > 0 (less chattering)."""
    return clip(s / boundary_layer, -1.0, 1.0) if boundary_layer > 0.0 else sign(s)


@jit_inline
def saturate(x: float, limit: float) -> float:
    return clip(x, -limit, limit)


@jit_inline
def friction_feedforward(velocity: float, coulomb: float, viscous: float) -> float:
    """Feedforward of eq. (27), f_c1 sgn(q') + f_c2 q', at the controller's velocity."""
    return coulomb * sign(velocity) + viscous * velocity


@jit_inline
def fhan(x1: float, x2: float, r0: float, h0: float) -> float:
    """Han's time-optimal synthesis function, eq. (4); x2 is already scaled by c."""
    d = r0 * h0 * h0
    d = d if d > 1e-300 else 1e-300  # guard d = r0 h0^2 > 0
    a0 = h0 * x2
    y = x1 + a0
    a1 = math.sqrt(d * (d + 8.0 * abs(y)))
    a2 = a0 + sign(y) * (a1 - d) / 2.0
    s1 = (sign(y + d) - sign(y - d)) / 2.0
    a = (a0 + y - a2) * s1 + a2
    s2 = (sign(a + d) - sign(a - d)) / 2.0
    return -r0 * (a / d - sign(a)) * s2 - r0 * sign(a)


@jit_inline
def observer_correct(
    s: np.ndarray, z: int, p: np.ndarray, o: int, n: int, y: float, c: int, b: int
) -> None:
    """Measurement update z <- z + L (y - z1) of lane b of chunk c.

    The n states are the rows from offset z of the state block; Phi, Gamma and L are
    packed in the n * n + 2 n rows from offset o of the parameter block, L last.
    """
    innovation = y - s[c, z + b]
    for i in range(n):
        s[c, z + i * LANES + b] += p[c, o + (n * n + n + i) * LANES + b] * innovation


@jit_inline
def observer_predict(
    s: np.ndarray, z: int, p: np.ndarray, o: int, n: int, u: float, c: int, b: int
) -> None:
    """Time update z <- Phi z + Gamma u over one control step, in place.

    Phi is upper triangular, so row i reads only z[i:], which rows 0..i-1 left untouched.
    """
    for i in range(n):
        acc = p[c, o + (n * n + i) * LANES + b] * u
        for j in range(i, n):
            acc += p[c, o + (n * i + j) * LANES + b] * s[c, z + j * LANES + b]
        s[c, z + i * LANES + b] = acc


def observer_gains(bandwidth: np.ndarray, n_states: int) -> np.ndarray:
    """beta_i = C(n, i) wo^i: the poles of (s + wo)^n, eq. (11)-(12) and Gao (2003)."""
    return np.stack([comb(n_states, i) * bandwidth**i for i in range(1, n_states + 1)], axis=1)


def integrator_chain(n_states: int, step_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact ZOH model of the observer's plant: z1' = z2, z2' = z3 + u, z3' = z4, ...

    The chain is nilpotent, so Phi = exp(A h) and Gamma = int_0^h exp(A s) ds e2 are finite
    series: Phi[i, j] = h^(j-i) / (j-i)!, Gamma[i] = h^(2-i) / (2-i)! for i <= 1.
    """
    n, h = n_states, step_s
    phi = np.zeros((n, n))
    for i in range(n):
        for j in range(i, n):
            phi[i, j] = h ** (j - i) / math.factorial(j - i)
    gamma = np.array([h ** (2 - i) / math.factorial(2 - i) if i <= 1 else 0.0 for i in range(n)])
    return phi, gamma


def observer_coefficients(bandwidth: np.ndarray, n_states: int, step_s: float) -> np.ndarray:
    """The ESO/GPIO, eq. (8), as a current discrete observer, packed per sample (B, n*n + 2n).

    Discretising the continuous observer (y held over the step) is not enough: the
    held measurement then lags the true one by a sawtooth that the high-gain observer
    turns into a bias of z3 proportional to the velocity, which the law feeds back as
    phantom damping. Instead (Miklosovic, Radke & Gao 2006, "Discrete implementation and
    generalization of the extended state observer"): predict with the exact ZOH model
    of the integrator chain and correct with the measurement of the same instant,
    z(k|k) = z(k|k-1) + L (y(k) - z1(k|k-1)), z(k+1|k) = Phi z(k|k) + Gamma u(k),
    with L placing all n poles of the error dynamics Phi (I - L C) at exp(-wo h), the
    image of the continuous design (s + wo)^n. Exact for a polynomial disturbance of
    degree n - 3; no step-size limit such as wo h < 2 for explicit Euler applies.
    """
    wo = np.asarray(bandwidth, dtype=float)
    n = n_states
    phi, gamma = integrator_chain(n, step_s)
    powers = np.stack([np.linalg.matrix_power(phi, k) for k in range(n + 1)])
    observability = powers[:n, 0, :]  # rows C Phi^k, C = e1
    last_column = np.linalg.solve(observability, np.eye(n)[:, -1])
    # Ackermann: L_pred = P(Phi) O^-1 e_n with P(z) = (z - exp(-wo h))^n; L = Phi^-1 L_pred
    pole = np.exp(-wo * step_s)
    coefficients = np.stack([comb(n, k) * (-pole) ** (n - k) for k in range(n + 1)], axis=1)
    characteristic = np.einsum("bk,kij->bij", coefficients, powers)
    gain = np.linalg.solve(phi, (characteristic @ last_column).T).T
    batch = wo.size
    return np.concatenate(
        [np.tile(phi.reshape(1, n * n), (batch, 1)), np.tile(gamma, (batch, 1)), gain], axis=1
    )
