"""Building blocks shared by the controllers: compiled scalar laws and observer discretisation."""

from __future__ import annotations

import math
from math import comb

import numba as nb
import numpy as np

jit_inline = nb.njit(cache=True, nogil=True, inline="always")


@jit_inline
def sign(x: float) -> float:
    if x > 0.0:
        return 1.0
    if x < 0.0:
        return -1.0
    return 0.0


@jit_inline
def switching(s: float, boundary_layer: float) -> float:
    """sgn(s), or the saturation s/phi inside a boundary layer phi > 0 (less chattering)."""
    if boundary_layer > 0.0:
        return min(1.0, max(-1.0, s / boundary_layer))
    return sign(s)


@jit_inline
def saturate(x: float, limit: float) -> float:
    return min(limit, max(-limit, x))


@jit_inline
def friction_feedforward(velocity: float, coulomb: float, viscous: float) -> float:
    """Feedforward of eq. (27), f_c1 sgn(q') + f_c2 q', at the controller's velocity."""
    return coulomb * sign(velocity) + viscous * velocity


@jit_inline
def fhan(x1: float, x2: float, r0: float, h0: float) -> float:
    """Han's time-optimal synthesis function, eq. (4); x2 is already scaled by c."""
    d = max(r0 * h0 * h0, 1e-300)  # guard d = r0 h0^2 > 0
    a0 = h0 * x2
    y = x1 + a0
    a1 = math.sqrt(d * (d + 8.0 * abs(y)))
    a2 = a0 + sign(y) * (a1 - d) / 2.0
    s1 = (sign(y + d) - sign(y - d)) / 2.0
    a = (a0 + y - a2) * s1 + a2
    s2 = (sign(a + d) - sign(a - d)) / 2.0
    return -r0 * (a / d - sign(a)) * s2 - r0 * sign(a)


@jit_inline
def eso3_update(z: np.ndarray, p: np.ndarray, o: int, u: float, y: float) -> None:
    """z <- Phi z + Gu u + Gy y for 3 states; Phi (9), Gu (3), Gy (3) packed in p from o."""
    z0, z1, z2 = z[0], z[1], z[2]
    for i in range(3):
        z[i] = (
            p[o + 3 * i] * z0
            + p[o + 3 * i + 1] * z1
            + p[o + 3 * i + 2] * z2
            + p[o + 9 + i] * u
            + p[o + 12 + i] * y
        )


@jit_inline
def gpio4_update(z: np.ndarray, p: np.ndarray, o: int, u: float, y: float) -> None:
    """z <- Phi z + Gu u + Gy y for 4 states; Phi (16), Gu (4), Gy (4) packed in p from o."""
    z0, z1, z2, z3 = z[0], z[1], z[2], z[3]
    for i in range(4):
        z[i] = (
            p[o + 4 * i] * z0
            + p[o + 4 * i + 1] * z1
            + p[o + 4 * i + 2] * z2
            + p[o + 4 * i + 3] * z3
            + p[o + 16 + i] * u
            + p[o + 20 + i] * y
        )


def observer_gains(bandwidth: np.ndarray, n_states: int) -> np.ndarray:
    """beta_i = C(n, i) wo^i: the poles of (s + wo)^n, eq. (11)-(12) and Gao (2003)."""
    return np.stack([comb(n_states, i) * bandwidth**i for i in range(1, n_states + 1)], axis=1)


def observer_coefficients(bandwidth: np.ndarray, n_states: int, step_s: float) -> np.ndarray:
    """Exact ZOH discretisation of the linear ESO/GPIO, packed per sample (B, n*n + 2n).

    Continuous observer, eq. (8): z' = M z + e_2 u + beta y with M = [-beta | shift].
    M + wo I is nilpotent (all poles at -wo), so exp(M h) is a finite series; no step-size
    limit such as wo h < 2 for explicit Euler applies.
    """
    wo = np.asarray(bandwidth, dtype=float)
    n = n_states
    beta = observer_gains(wo, n)
    batch = wo.size
    M = np.zeros((batch, n, n))
    M[:, :, 0] = -beta
    M[:, np.arange(n - 1), np.arange(1, n)] = 1.0
    N = M + wo[:, None, None] * np.eye(n)
    term = np.broadcast_to(np.eye(n), (batch, n, n)).copy()
    series = term.copy()
    for k in range(1, n):
        term = term @ N * (step_s / k)
        series = series + term
    Phi = np.exp(-wo * step_s)[:, None, None] * series
    inputs = np.zeros((batch, n, 2))
    inputs[:, 1, 0] = 1.0
    inputs[:, :, 1] = beta
    Gamma = np.linalg.solve(M, (Phi - np.eye(n)) @ inputs)
    return np.concatenate([Phi.reshape(batch, n * n), Gamma[:, :, 0], Gamma[:, :, 1]], axis=1)
