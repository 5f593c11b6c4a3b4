"""Friction through the whole mass matrix in full-arm mode (`sim.arm.physics_step` with two
or more moving joints): each joint's exact step (`sim.physics.link_step`) on its
effective inertia 1 / (M^-1)_jj, the other joints' friction acting on it through M^-1,
a stuck joint's friction from the stuck joints' box-constrained problem, as on a real
arm; tested against CRBA and RNEA in `tests/test_arm_friction.py`, and against RK4 on
M^-1 (tau - nle - f) through identification in `tests/test_identify_arm_reference.py`.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pinocchio as pin

from gaintune.sim.physics import link_coefficient_rows, link_step
from gaintune.sim.plant import PlantInputs

# The coupled step's friction (`coupled_step`, `held_friction`): iterated until no joint's
# moves by more than this (a torque error of 1e-6 Nm moves the UR5's wrist by about 1e-10
# rad a step), at most so many steps again or Gauss-Seidel sweeps
FRICTION_TOLERANCE_NM = 1e-6
FRICTION_PASSES = 20
GAUSS_SEIDEL_SWEEPS = 100


def weightless(model: pin.Model) -> pin.Model:
    """The model without gravity: ABA at rest is then M^-1 times the torque."""
    copy = model.copy()
    copy.gravity = pin.Motion.Zero()
    return copy


def inverse_mass(pool: Any, q_rad: np.ndarray, *, threads: int) -> np.ndarray:
    """(B, J, J) M^-1 at each sample's angle (q_rad (B, J)): column k is ABA's acceleration
    at rest under a unit torque on joint k, in the model without gravity (`inertial_pools`),
    one batched ABA per joint (pinocchio has no batched M^-1)."""
    batch, joints = q_rad.shape
    rest = np.zeros((joints, batch), order="F")
    column = np.zeros((joints, batch), order="F")
    delassus = np.empty((batch, joints, joints))
    unit = np.zeros((joints, batch), order="F")
    for k in range(joints):
        unit[k] = 1.0
        pin.abaInParallel(threads, pool, q_rad.T, rest, unit, column)
        delassus[:, :, k] = column.T
        unit[k] = 0.0
    return delassus


def coupled_step(
    q_rad: np.ndarray,
    v_rad_s: np.ndarray,
    free: np.ndarray,
    *,
    delassus: np.ndarray,
    ripple_nm: np.ndarray,
    drive: tuple[Any, ...],  # `sim.actuators.drive_ripple`'s, or `STILL_DRIVE`
    h_s: float,
    inputs: PlantInputs,
) -> tuple[np.ndarray, np.ndarray]:
    """Every joint's `link_step` on its effective inertia 1 / (M^-1)_jj, under the rigid
    body's acceleration without friction (`free`, (B, J)) less what the other joints'
    friction does to it through M^-1 (`delassus`, (B, J, J)).

    The others' friction is first each sliding joint's at the step's start and each stuck
    joint's holding torque (`held_friction`). Each joint's step then implies the friction
    it had on average over the step, stops, sticking and breakaways within it included
    (its torque less its inertia times its velocity's change, over h), and the step is
    taken again with those, until they settle (`FRICTION_TOLERANCE_NM`, at most
    `FRICTION_PASSES`; each sample on its own, so its result does not depend on the batch
    it runs in): a joint that stops or reverses within the step pushes the others with
    the friction it had, not with the one it started with, and a joint that the drive's
    ripple keeps moving about a hold pushes them with its ripple-averaged friction. The
    other joints' ripple acts on a joint through (M^-1)_jj only: its share through the
    off-diagonal terms (an angle of about 1e-7 rad) is left out."""
    coulomb = np.broadcast_to(inputs.coulomb_nm, v_rad_s.shape)
    viscous = np.broadcast_to(inputs.viscous_nm_s, v_rad_s.shape)
    own = np.diagonal(delassus, axis1=1, axis2=2)
    inertia = 1.0 / own
    link = link_coefficient_rows(inertia, viscous, h_s)
    friction = held_friction(
        v_rad_s, free, delassus=delassus, inertia=inertia, coulomb_nm=coulomb, viscous_nm_s=viscous
    )
    settling = np.ones(v_rad_s.shape[0], dtype=bool)
    for _ in range(FRICTION_PASSES):
        others = np.einsum("bjm,bm->bj", delassus, friction) - own * friction
        net = inertia * (free - others)  # every torque on the joint but its own friction
        q_next, v_next = link_step(q_rad, v_rad_s, net, ripple_nm, link, h_s, coulomb, drive)
        implied = net - inertia * (v_next - v_rad_s) / h_s
        settled = np.max(np.abs(implied - friction), axis=1) <= FRICTION_TOLERANCE_NM
        settling &= ~settled  # a settled sample keeps the friction its step was taken with
        if not settling.any():
            break
        friction = np.where(settling[:, None], implied, friction)
    return q_next, v_next


def held_friction(
    v_rad_s: np.ndarray,
    free: np.ndarray,
    *,
    delassus: np.ndarray,
    inertia: np.ndarray,
    coulomb_nm: np.ndarray,
    viscous_nm_s: np.ndarray,
) -> np.ndarray:
    """(B, J) each joint's friction at the step's start: eq. (27)'s for a sliding joint;
    for a stuck one (v = 0), what holds it, if that is within its Coulomb level.

    The joints stuck together are one box-constrained problem, solved by projected
    Gauss-Seidel on M^-1: each stuck joint's f_k is the torque that leaves it at rest
    given the others', clipped to +-f_c1, until no f_k moves by more than
    `FRICTION_TOLERANCE_NM` (each sample on its own, at most `GAUSS_SEIDEL_SWEEPS`). So a
    joint held by friction carries the others as a locked joint would, and one that
    friction cannot hold breaks away with f_c1 (`link_step` takes the same decision on
    the same torque)."""
    friction = coulomb_nm * np.sign(v_rad_s) + viscous_nm_s * v_rad_s  # stuck: 0 to start
    stuck = v_rad_s == 0.0
    columns = np.flatnonzero(stuck.any(axis=0))
    solving = stuck.any(axis=1)
    for _ in range(GAUSS_SEIDEL_SWEEPS if columns.size else 0):
        moved = np.zeros(v_rad_s.shape[0])
        for k in columns:
            pushed = free[:, k] - np.einsum("bm,bm->b", delassus[:, k, :], friction)
            holding = inertia[:, k] * pushed + friction[:, k]  # all but its own friction
            limit = coulomb_nm[:, k]
            held = np.where(stuck[:, k] & solving, np.clip(holding, -limit, limit), friction[:, k])
            moved = np.maximum(moved, np.abs(held - friction[:, k]))
            friction[:, k] = held
        solving &= ~(moved <= FRICTION_TOLERANCE_NM)  # a NaN sample runs to the last sweep
        if not solving.any():
            break
    return friction
