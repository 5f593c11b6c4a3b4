"""Friction through the whole mass matrix in arm mode (`sim.arm_friction.coupled_step`), one
physics step against the constrained rigid-body equations M a = tau - g - f built from
pinocchio's CRBA and RNEA (not the ABA the step runs on): a joint held by friction
carries the others as a locked joint, one that friction cannot hold breaks away with
its Coulomb level, and sliding joints' friction moves every joint through M^-1."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from gaintune.sim.arm import ArmPlant, SampleFriction, arm_plant_of, physics_step
from gaintune.sim.physics import STILL_DRIVE
from gaintune.sim.robot import load_model
from gaintune.sim.scenario import Scenario

HOME = np.array([0.0, -1.2, 1.3, -1.5, -1.5, 0.0])  # the UR5 bent: M far from diagonal
HELD_NM = 1e4  # a Coulomb level no torque here reaches: the joint stays stuck
H_S = 1e-3
# the friction solves stop where no torque moves by 1e-6 Nm
# (`sim.arm_friction.FRICTION_TOLERANCE_NM`): through M^-1 (entries up to about 60 /
# kg m^2) and h, about 1e-10 rad/s of a velocity
VELOCITY_TOLERANCE_RAD_S = 1e-9


def plant_with(coulomb_nm: np.ndarray, viscous_nm_s: np.ndarray) -> ArmPlant:
    sc = Scenario(mode="arm", home=HOME.tolist(), duration_s=0.1, actuator="ideal")
    friction = SampleFriction(coulomb_nm[None, :], viscous_nm_s[None, :])
    return arm_plant_of(sc).with_friction(friction, 0.0)


def rigid_body(q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """M(q) and the bias torques (gravity, Coriolis) from pinocchio's CRBA and RNEA."""
    model, _ = load_model("ur5")
    upper = np.triu(pin.crba(model, model.createData(), q))  # CRBA fills the upper triangle
    bias = pin.rnea(model, model.createData(), q, v, np.zeros(6))
    return upper + np.triu(upper, 1).T, np.asarray(bias)


def step(
    plant: ArmPlant, v: np.ndarray, tau: np.ndarray, h_s: float = H_S
) -> tuple[np.ndarray, np.ndarray]:
    """One physics step of one sample from HOME."""
    accel = np.zeros((6, 1), order="F")
    q_next, v_next = physics_step(
        plant,
        HOME[None, :],
        v[None, :],
        tau[None, :],
        np.zeros((1, 6)),
        drive=STILL_DRIVE,
        i=0,
        h=h_s,
        accel=accel,
    )
    return q_next[0], v_next[0]


def locked_solution(
    free: list[int], tau: np.ndarray, friction_nm: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The joints in `free` accelerate, the others are locked (a = 0): M_ff a_f = (tau -
    g - f)_f, and each locked joint's friction is what holds it. (a (6,), f_locked)."""
    mass, bias = rigid_body(HOME, np.zeros(6))
    rhs = tau - bias - friction_nm
    a = np.zeros(6)
    a[free] = np.linalg.solve(mass[np.ix_(free, free)], rhs[free])
    return a, (tau - bias - mass @ a)


def test_a_joint_held_by_friction_carries_the_others_as_a_locked_joint() -> None:
    """Shoulder lift free, every other joint held: it accelerates under 5 Nm with the
    locked arm's inertia M_11 (2.99 kg m^2 here), not the free arm's 1 / (M^-1)_11 (1.63),
    which friction on each joint's own inertia after the free arm's ABA gave."""
    coulomb = np.full(6, HELD_NM)
    coulomb[1] = 0.0
    plant = plant_with(coulomb, np.zeros(6))
    _, bias = rigid_body(HOME, np.zeros(6))
    push = np.zeros(6)
    push[1] = 5.0
    _, v_next = step(plant, np.zeros(6), bias + push)
    expected, holding = locked_solution([1], bias + push, np.zeros(6))
    np.testing.assert_allclose(v_next[1], H_S * expected[1], rtol=0, atol=VELOCITY_TOLERANCE_RAD_S)
    assert np.all(v_next[[0, 2, 3, 4, 5]] == 0.0)  # held exactly
    assert np.all(np.abs(holding) < HELD_NM) and np.max(np.abs(holding)) > 0.1  # really held
    mass, _ = rigid_body(HOME, np.zeros(6))
    own = 1.0 / np.linalg.inv(mass)[1, 1]
    assert abs(mass[1, 1] / own - 1.0) > 0.5  # the two readings differ here


def test_a_joint_that_friction_cannot_hold_breaks_away_with_its_coulomb_level() -> None:
    """The elbow pushed by 30 Nm against 2 Nm of Coulomb friction, the shoulder lift
    frictionless, the rest held: both move as the two-joint arm under the elbow's
    kinetic friction."""
    coulomb = np.full(6, HELD_NM)
    coulomb[1], coulomb[2] = 0.0, 2.0
    plant = plant_with(coulomb, np.zeros(6))
    _, bias = rigid_body(HOME, np.zeros(6))
    push = np.zeros(6)
    push[2] = 30.0
    _, v_next = step(plant, np.zeros(6), bias + push)
    kinetic = np.zeros(6)
    kinetic[2] = 2.0
    expected, _ = locked_solution([1, 2], bias + push, kinetic)
    assert expected[2] > 0.0  # the direction the friction was taken against
    np.testing.assert_allclose(
        v_next[[1, 2]], H_S * expected[[1, 2]], rtol=0, atol=VELOCITY_TOLERANCE_RAD_S
    )
    assert np.all(v_next[[0, 3, 4, 5]] == 0.0)


def test_a_joint_that_stops_within_the_step_pushes_the_others_with_the_friction_it_had() -> None:
    """The elbow sliding against 2 Nm of Coulomb friction stops 40 % into the step and is
    held from then on; the shoulder lift (frictionless, 2 Nm pushing it) feels the
    elbow's kinetic friction until then and moves as the locked arm after: the velocity
    change of the two phases, each from CRBA and RNEA. (Taking the elbow's friction at
    the step's start, or one correction of it, missed by 80 % and 12 %.)"""
    coulomb = np.full(6, HELD_NM)
    coulomb[1], coulomb[2] = 0.0, 2.0
    plant = plant_with(coulomb, np.zeros(6))
    _, gravity = rigid_body(HOME, np.zeros(6))
    push = np.zeros(6)
    push[1] = 2.0
    tau = gravity + push
    kinetic = np.zeros(6)
    kinetic[2] = 2.0
    sliding, _ = locked_solution([1, 2], tau, kinetic)  # both move, the elbow decelerating
    assert sliding[2] < 0.0
    v = np.zeros(6)
    v[2] = -0.4 * H_S * sliding[2]  # it stops at 0.4 h
    mass, bias = rigid_body(HOME, v)
    free = [1, 2]
    rhs = (tau - bias - kinetic)[free]
    first = np.linalg.solve(mass[np.ix_(free, free)], rhs)
    stop_s = v[2] / -first[1]
    then = (tau - bias)[1] / mass[1, 1]  # the elbow held: the shoulder alone moves
    assert abs((tau - bias)[2] - mass[2, 1] * then) < 2.0  # and the elbow stays held
    _, v_next = step(plant, v, tau)
    expected = first[0] * stop_s + then * (H_S - stop_s)
    np.testing.assert_allclose(v_next[1], expected, rtol=1e-6)
    assert v_next[2] == 0.0 and np.all(v_next[[0, 3, 4, 5]] == 0.0)


def test_sliding_joints_friction_moves_every_joint_through_the_mass_matrix() -> None:
    """Every joint sliding under Coulomb and viscous friction: the step's velocity change
    is M^-1 (tau - bias - f) held over the step (a step of 1e-7 s, so that M at the
    midpoint is M at home and the viscous decay within the step is below the tolerance)."""
    coulomb = np.array([3.0, 3.5, 2.0, 1.0, 0.8, 0.5])
    viscous = np.array([4.0, 5.0, 3.0, 1.2, 1.0, 0.6])
    plant = plant_with(coulomb, viscous)
    v = np.array([0.3, -0.2, 0.4, -0.5, 0.6, -0.7])
    tau = np.array([10.0, -40.0, 15.0, 2.0, -1.0, 0.5])
    h = 1e-7
    _, v_next = step(plant, v, tau, h)
    mass, bias = rigid_body(HOME, v)
    expected = np.linalg.solve(mass, tau - bias - coulomb * np.sign(v) - viscous * v)
    np.testing.assert_allclose((v_next - v) / h, expected, rtol=1e-5, atol=1e-6)
    # the friction's own joint alone would miss by much more (the arm mode before)
    own = np.linalg.solve(mass, tau - bias) - (coulomb * np.sign(v) + viscous * v) / np.diag(mass)
    assert np.max(np.abs(own - expected)) > 100 * 1e-5 * np.max(np.abs(expected))
