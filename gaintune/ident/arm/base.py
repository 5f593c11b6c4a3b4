"""The arm's base inertial parameters, found numerically.

The joint torques are linear in the links' standard parameters theta (10 per moving body,
pinocchio's order: m, m c_x, m c_y, m c_z, I_xx, I_xy, I_yy, I_xz, I_yz, I_zz about the
joint frame's origin): tau = Y(q, q', q'') theta, Y from pinocchio's
`computeJointTorqueRegressor`. Some columns of Y are zero for every motion and others
are linear combinations of the rest, so only the base parameters are identifiable
(Gautier 1990). They are found as Gautier's numerical method does: Y stacked over
`BASE_SAMPLES` random (q, q', q'') is factored by QR with column pivoting,
Y P = Q [R11 R12], and the rank r is the number of |R_ii| above `RANK_TOLERANCE` times
|R_00|. Then Y theta = Y_b beta with Y_b the r independent columns and

    beta = theta_independent + R11^-1 R12 theta_dependent = B theta,

B (r, 10 n) the base projection. The samples are random, not the log's: the base set
is a property of the arm's structure, and the same B maps the URDF's, the fitted and
(in the tests) the true inertials to comparable base parameters.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from scipy.linalg import qr, solve_triangular

BASE_SAMPLES = 300
RANK_TOLERANCE = 1e-8  # |R_ii| / |R_00| below this: a dependent column
LINK_PARAMETERS = ("m", "mcx", "mcy", "mcz", "Ixx", "Ixy", "Iyy", "Ixz", "Iyz", "Izz")


@dataclass(frozen=True)
class BaseProjection:
    """beta = matrix @ theta; `independent` indexes the columns of Y kept."""

    matrix: np.ndarray  # (r, 10 n)
    independent: np.ndarray  # (r,) column indices of the standard parameters
    names: tuple[str, ...]  # (r,) each base parameter by its leading standard one

    @property
    def rank(self) -> int:
        return int(self.independent.size)


def standard_parameters(model: pin.Model) -> np.ndarray:
    """theta (10 n) of the model's moving bodies (pinocchio's inertias, joint frames)."""
    return np.concatenate(
        [model.inertias[j].toDynamicParameters() for j in range(1, model.njoints)]
    )


def parameter_names(model: pin.Model) -> list[str]:
    """'<joint>.<parameter>' for each entry of theta: the body a joint moves."""
    return [f"{model.names[j]}.{p}" for j in range(1, model.njoints) for p in LINK_PARAMETERS]


def regressor(
    model: pin.Model, data: pin.Data, q: np.ndarray, v: np.ndarray, a: np.ndarray
) -> np.ndarray:
    """Y (nv, 10 n) at one sample: pinocchio's joint torque regressor (a copy)."""
    return np.array(pin.computeJointTorqueRegressor(model, data, q, v, a))


def base_projection(model: pin.Model, seed: int = 0) -> BaseProjection:
    """The base projection of the model, by pivoted QR of Y stacked over random motions
    within the joint limits (+-pi where a joint has none)."""
    rng = np.random.default_rng(seed)
    data = model.createData()
    lower = np.maximum(model.lowerPositionLimit, -np.pi)
    upper = np.minimum(model.upperPositionLimit, np.pi)
    rows = [
        regressor(
            model,
            data,
            rng.uniform(lower, upper),
            rng.normal(size=model.nv),
            rng.normal(size=model.nv),
        )
        for _ in range(BASE_SAMPLES)
    ]
    stacked = np.vstack(rows)
    _, r, order = qr(stacked, mode="economic", pivoting=True)
    diagonal = np.abs(np.diag(r))
    rank = int(np.sum(diagonal > RANK_TOLERANCE * diagonal[0]))
    combination = solve_triangular(r[:rank, :rank], r[:rank, rank:])
    matrix = np.zeros((rank, stacked.shape[1]))
    matrix[:, order[:rank]] = np.eye(rank)
    matrix[:, order[rank:]] = combination
    matrix[np.abs(matrix) < 1e-10] = 0.0  # round-off of exact zero combinations
    independent = np.sort(order[:rank])
    names = parameter_names(model)
    # rows in the order of their leading column, so that the set reads as theta does
    rows_by_column = np.argsort(order[:rank])
    return BaseProjection(matrix[rows_by_column], independent, tuple(names[i] for i in independent))
