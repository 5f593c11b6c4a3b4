"""A whole-arm excitation: a finite Fourier series per joint (Swevers, Ganseman, Tukel,
De Schutter & Van Brussel 1997, "Optimal robot excitation and identification", eq. 10),

    q_j(t) = q_j,home + sum over l = 1..L of (a_jl sin(l w t) - b_jl cos(l w t)) / (l w)
             - (the same at t = 0),

periodic in 1 / `base_hz`, starting at home, with q' and q'' in closed form. Each joint's
last harmonic is set by the others so that q'(0) = sum_l a_jl = 0 and
q''(0) = w sum_l l b_jl = 0: the plan starts at rest at home and ends there after every
whole period (a trajectory controller holding home can start it without a jump in
velocity or acceleration, and stop it without one). The free coefficients minimise the
condition number of the regression the identification solves (the base regressor and
the friction columns over one period, columns scaled to unit norm, as `identify_arm`'s
check) under the joint position limits (within the URDF's
and `excursion_rad` of home), 90 % of the velocity limits and 90 % of the effort limits
(the URDF's torque by pinocchio's rnea along the plan, friction not included), by
scipy's SLSQP from a seeded random start. Self-collision and the workspace are NOT
checked: the plan is the user's to check in a viewer before it runs.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
from scipy.optimize import minimize

from gaintune.ident.arm.base import BaseProjection, base_projection
from gaintune.ident.arm.regression import Motion, raw_columns
from gaintune.ident.rosbag_plan import plan_typestore, trajectory_message, write_trajectory_bag
from gaintune.sim.robot import urdf_home

LIMIT_SHARE = 0.9  # of the velocity and effort limits
GRID_SAMPLES = 60  # per period, where the condition number and the limits are evaluated
BASE_HZ = 0.1  # the series' fundamental: a 10 s period
SIGN_WIDTH_RAD_S = 0.1  # the design's smooth sign of q' (the fit uses the exact one)


@dataclass(frozen=True, kw_only=True)
class ArmPlan:
    """The plan on `time_s`: position, velocity (N, n) and what was achieved."""

    joints: tuple[str, ...]
    time_s: np.ndarray
    position_rad: np.ndarray
    velocity_rad_s: np.ndarray
    condition_number: float
    initial_condition_number: float
    peak_velocity_share: float  # of the velocity limits, the largest over joints
    peak_torque_share: float  # of the effort limits
    optimiser_message: str


def fourier_motion(
    coefficients: np.ndarray, home: np.ndarray, base_hz: float, t_s: np.ndarray
) -> Motion:
    """q, q', q'' (N, n) of the series; coefficients (n, 2, L): a then b."""
    harmonics = coefficients.shape[2]
    w = 2 * np.pi * base_hz * np.arange(1, harmonics + 1)  # (L,)
    phase = np.outer(t_s, w)  # (N, L)
    a, b = coefficients[:, 0, :], coefficients[:, 1, :]  # (n, L)
    sin, cos = np.sin(phase), np.cos(phase)
    q = (sin / w) @ a.T - (cos / w) @ b.T + (1.0 / w) @ b.T  # minus its value at t = 0
    v = cos @ a.T + sin @ b.T
    acc = -(sin * w) @ a.T + (cos * w) @ b.T
    return Motion(home + q, v, acc, 0)


def at_rest_coefficients(free: np.ndarray) -> np.ndarray:
    """(n, 2, L) coefficients from the first L - 1 harmonics' (n, 2, L - 1): the last a
    and b of each joint cancel the others' velocity and acceleration at t = 0
    (q'(0) = sum_l a_l, q''(0) = w sum_l l b_l)."""
    a, b = free[:, 0, :], free[:, 1, :]
    harmonic = np.arange(1, free.shape[2] + 1)
    last = free.shape[2] + 1
    a_last = -a.sum(axis=1)
    b_last = -(b @ harmonic) / last
    return np.stack([np.column_stack([a, a_last]), np.column_stack([b, b_last])], axis=1)


def _shares(model: pin.Model, motion: Motion) -> tuple[np.ndarray, np.ndarray]:
    """(|q'| / v_max, |tau| / tau_max) over the grid, (N, n) each."""
    data = model.createData()
    torque = np.array(
        [
            pin.rnea(model, data, q, v, a)
            for q, v, a in zip(
                motion.position_rad, motion.velocity_rad_s, motion.acceleration_rad_s2, strict=True
            )
        ]
    )
    return np.abs(motion.velocity_rad_s) / model.velocityLimit, np.abs(torque) / model.effortLimit


def _smooth_sign(velocity_rad_s: np.ndarray) -> np.ndarray:
    """tanh(q' / SIGN_WIDTH_RAD_S): the design's Coulomb column, smooth in the
    coefficients (the exact sign's condition number is piecewise constant in them, and
    SLSQP's finite-difference gradient of it is zero or a jump)."""
    return np.tanh(velocity_rad_s / SIGN_WIDTH_RAD_S)


def _condition(model: pin.Model, motion: Motion, projection: BaseProjection) -> float:
    """The condition number of the unfiltered regression (columns scaled to unit norm)."""
    columns = raw_columns(model, projection, motion, _smooth_sign)
    x = columns.reshape(-1, projection.rank + 3 * model.nv)
    x = x / np.maximum(np.linalg.norm(x, axis=0), 1e-12)
    return float(np.linalg.cond(x))


@dataclass(frozen=True, kw_only=True)
class _Design:
    """The optimisation: the series' coefficients x (n * 2 * L) to a motion, its cost
    and its margins to the limits on the grid (all >= 0: feasible)."""

    model: pin.Model
    projection: BaseProjection
    home: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    base_hz: float
    harmonics: int

    @property
    def grid(self) -> np.ndarray:
        return np.arange(GRID_SAMPLES) / (GRID_SAMPLES * self.base_hz)

    @property
    def free_coefficients(self) -> int:
        """Per joint, a and b of every harmonic but the last (`at_rest_coefficients`)."""
        return self.model.nv * 2 * (self.harmonics - 1)

    def motion(self, x: np.ndarray, t_s: np.ndarray) -> Motion:
        free = x.reshape(self.model.nv, 2, self.harmonics - 1)
        return fourier_motion(at_rest_coefficients(free), self.home, self.base_hz, t_s)

    def condition(self, x: np.ndarray) -> float:
        return _condition(self.model, self.motion(x, self.grid), self.projection)

    def cost(self, x: np.ndarray) -> float:
        return float(np.log(self.condition(x)))

    def margins(self, x: np.ndarray) -> np.ndarray:
        motion = self.motion(x, self.grid)
        velocity, torque = _shares(self.model, motion)
        q = motion.position_rad
        return np.concatenate(
            [
                (q - self.lower).ravel(),
                (self.upper - q).ravel(),
                (LIMIT_SHARE - velocity).ravel(),
                (LIMIT_SHARE - torque).ravel(),
            ]
        )


def _optimised(design: _Design, start: np.ndarray, max_iterations: int) -> tuple[np.ndarray, str]:
    """SLSQP from a feasible start; the best feasible iterate it went through (its last
    one may lie outside the limits when the iterations run out) and its message."""
    best: dict[str, Any] = {"cost": design.cost(start), "x": start}

    def keep_if_better(x: np.ndarray) -> None:
        if np.min(design.margins(x)) >= -1e-9 and (cost := design.cost(x)) < best["cost"]:
            best.update(cost=cost, x=x.copy())

    result = minimize(
        design.cost,
        start,
        method="SLSQP",
        constraints=[{"type": "ineq", "fun": design.margins}],
        options={"maxiter": max_iterations},
        callback=keep_if_better,
    )
    keep_if_better(result.x)
    if best["x"] is start:
        return start, f"{result.message}; no iterate inside the limits improved on the start"
    return best["x"], str(result.message)


def arm_plan(
    model: pin.Model,
    duration_s: float,
    *,
    base_hz: float = BASE_HZ,
    harmonics: int = 5,
    excursion_rad: float = 1.0,
    step_s: float = 1e-3,
    seed: int = 0,
    max_iterations: int = 60,
) -> ArmPlan:
    """The optimised plan, `duration_s` long (whole periods of 1 / base_hz or not)."""
    home = urdf_home(model)
    design = _Design(
        model=model,
        projection=base_projection(model),
        home=home,
        lower=np.maximum(model.lowerPositionLimit, home - excursion_rad),
        upper=np.minimum(model.upperPositionLimit, home + excursion_rad),
        base_hz=base_hz,
        harmonics=harmonics,
    )
    if harmonics < 2:
        raise ValueError(
            f"harmonics: at least 2 (the last one brings the plan to rest), not {harmonics}"
        )
    start = np.random.default_rng(seed).normal(0.0, 1.0, design.free_coefficients)
    while np.min(design.margins(start)) < 0.0:  # a feasible start: SLSQP then stays near
        start *= 0.7
    best, message = _optimised(design, start, max_iterations)
    motion = design.motion(best, np.arange(round(duration_s / step_s)) * step_s)
    velocity, torque = _shares(model, design.motion(best, design.grid))
    return ArmPlan(
        joints=tuple(model.names[1:]),
        time_s=np.arange(round(duration_s / step_s)) * step_s,
        position_rad=motion.position_rad,
        velocity_rad_s=motion.velocity_rad_s,
        condition_number=design.condition(best),
        initial_condition_number=design.condition(start),
        peak_velocity_share=float(velocity.max()),
        peak_torque_share=float(torque.max()),
        optimiser_message=message,
    )


def whole_periods(duration_s: float, base_hz: float = BASE_HZ) -> bool:
    """Whether a plan of `duration_s` ends where it starts, at rest at home."""
    periods = duration_s * base_hz
    return periods >= 1.0 - 1e-9 and abs(periods - round(periods)) < 1e-9


def write_arm_plan_bag(plan: ArmPlan, path: str | Path) -> None:
    """The plan as a bag of one JointTrajectory of every joint (`ident.rosbag_plan`):
    positions and velocities every sample, for the trajectory controller to follow."""
    store = plan_typestore()
    message = trajectory_message(
        store, list(plan.joints), plan.time_s, plan.position_rad, plan.velocity_rad_s
    )
    write_trajectory_bag(path, message, store)


def write_arm_plan(plan: ArmPlan, path: str) -> None:
    """The plan as a CSV: t, then <joint>.q (rad) and <joint>.v (rad/s) per joint."""
    header = ["t"] + [f"{j}.{kind}" for j in plan.joints for kind in ("q", "v")]
    columns = [plan.time_s]
    for j in range(len(plan.joints)):
        columns += [plan.position_rad[:, j], plan.velocity_rad_s[:, j]]
    np.savetxt(
        path,
        np.column_stack(columns),
        delimiter=",",
        header=",".join(header),
        comments="",
        fmt="%.10g",
    )
