"""Physically consistent inertials that reproduce the fitted base parameters.

A least-squares beta may belong to no physical arm. Each body is parametrised instead by
the log-Cholesky factor of its pseudo-inertia (Rucker & Wensing 2022, "Smooth Parameter
Optimization for Rigid-Body Dynamics", eq. 9-12; pinocchio's `LogCholeskyParameters`):
J = U U^T with U upper triangular of positive diagonal, so every phi in R^10 is a
body with positive mass and a positive definite pseudo-inertia, which implies the
inertia tensor's triangle inequalities (Wensing et al. 2017). `consistent_fit` solves

    min over phi, f of || C ([B theta(phi); f] - beta_ls) ||^2
                       + lambda || (theta(phi) - theta_urdf) / s ||^2

with scipy's `least_squares` from the URDF's inertials, C the Cholesky factor of the
regression's normal matrix (so the first term is the data's residual sum of squares in
excess of the least-squares one), f the friction (free) and the small lambda pulling the
directions the log cannot see (B's null space) to the URDF, s each body's mass and
mass times squared radius of gyration for scale.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from scipy.optimize import least_squares

from gaintune.ident.arm.base import BaseProjection, standard_parameters

REGULARISATION = 1e-8  # lambda relative to the normal matrix's mean diagonal (1e-6 moved a
# determined parameter by 5 % in the tests; 1e-8 keeps the data's optimum)
MIN_MASS_KG = 1e-6  # a massless body of the URDF starts at this mass
MAX_EVALUATIONS = 10_000


@dataclass(frozen=True, kw_only=True)
class ConsistentFit:
    standard: np.ndarray  # theta (10 n) of the consistent bodies
    friction: np.ndarray  # (3 n) coulomb, viscous, offset per joint
    base: np.ndarray  # B theta: the base parameters of the consistent bodies
    cost_increase: float  # residual sum of squares over the least-squares one, Nm^2
    success: bool
    message: str


def log_cholesky_of(dynamic: np.ndarray) -> np.ndarray:
    """phi of one body's dynamic parameters (eq. 9's inverse): U from J = U U^T."""
    pseudo = pin.Inertia.FromDynamicParameters(dynamic).toPseudoInertia().toMatrix()
    pseudo = pseudo + 1e-9 * max(np.trace(pseudo), MIN_MASS_KG) * np.eye(4)
    flip = np.eye(4)[::-1]
    upper = flip @ np.linalg.cholesky(flip @ pseudo @ flip) @ flip  # J = U U^T
    scale = upper[3, 3]
    u = upper / scale
    return np.array(
        [
            np.log(scale),
            np.log(u[0, 0]),
            np.log(u[1, 1]),
            np.log(u[2, 2]),
            u[0, 1],
            u[1, 2],
            u[0, 2],
            u[0, 3],
            u[1, 3],
            u[2, 3],
        ]
    )


def standard_of(phi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(theta (10 n), d theta / d phi block diagonal (10 n, 10 n)) of all bodies."""
    bodies = phi.size // 10
    theta = np.empty(phi.size)
    jacobian = np.zeros((phi.size, phi.size))
    for b in range(bodies):
        part = slice(10 * b, 10 * b + 10)
        body = pin.LogCholeskyParameters(phi[part])
        theta[part] = body.toDynamicParameters()
        jacobian[part, part] = body.calculateJacobian()
    return theta, jacobian


def _scale(theta: np.ndarray) -> np.ndarray:
    """Per entry: the body's mass for m and m c, its mean inertia for the tensor."""
    s = np.empty(theta.size)
    for b in range(theta.size // 10):
        mass = max(theta[10 * b], 1e-3)
        inertia = max((theta[10 * b + 4] + theta[10 * b + 6] + theta[10 * b + 9]) / 3, 1e-5)
        s[10 * b : 10 * b + 4] = mass * np.array([1.0, 0.1, 0.1, 0.1])
        s[10 * b + 4 : 10 * b + 10] = inertia
    return s


def consistent_fit(
    model: pin.Model,
    projection: BaseProjection,
    least_squares_solution: np.ndarray,
    normal_matrix: np.ndarray,
) -> ConsistentFit:
    """The consistent bodies and friction nearest the least-squares solution in the
    data's metric, from the URDF's inertials (the model's)."""
    r = projection.rank
    prior = standard_parameters(model)
    scale = _scale(prior)
    factor = np.linalg.cholesky(normal_matrix).T  # C^T C = X^T X
    weight = np.sqrt(REGULARISATION * np.mean(np.diag(normal_matrix)))
    n_theta = prior.size

    def unpack(x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        theta, d_theta = standard_of(x[:n_theta])
        return theta, d_theta, np.concatenate([projection.matrix @ theta, x[n_theta:]])

    def residual(x: np.ndarray) -> np.ndarray:
        theta, _, full = unpack(x)
        data = factor @ (full - least_squares_solution)
        return np.concatenate([data, weight * (theta - prior) / scale])

    def jacobian(x: np.ndarray) -> np.ndarray:
        _, d_theta, _ = unpack(x)
        d_full = np.zeros((r + x.size - n_theta, x.size))
        d_full[:r, :n_theta] = projection.matrix @ d_theta
        d_full[r:, n_theta:] = np.eye(x.size - n_theta)
        d_prior = np.zeros((n_theta, x.size))
        d_prior[:, :n_theta] = (weight / scale)[:, None] * d_theta
        return np.vstack([factor @ d_full, d_prior])

    bodies = [log_cholesky_of(prior[10 * b : 10 * b + 10]) for b in range(n_theta // 10)]
    start = np.concatenate([*bodies, least_squares_solution[r:]])
    result = least_squares(
        residual, start, jac=jacobian, method="lm", x_scale="jac", max_nfev=MAX_EVALUATIONS
    )
    theta, _, full = unpack(result.x)
    data_part = factor @ (full - least_squares_solution)
    return ConsistentFit(
        standard=theta,
        friction=result.x[n_theta:],
        base=full[:r],
        cost_increase=float(data_part @ data_part),
        success=bool(result.success),
        message=str(result.message),
    )
