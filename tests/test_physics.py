"""The plant's update written once (`sim.physics`): its compiled form (the joint kernel)
and its NumPy form (the arm loop) agree to the bit, the step against the analytic
solutions of eq. (27) (a held torque, a reversal that sticks or breaks away), and the
divergence guard fails a run at the same step in both modes."""

from __future__ import annotations

import numba as nb
import numpy as np
import pytest

from gaintune.sim.actuators import actuator_step, drive_ripple, two_mass
from gaintune.sim.physics import (
    STILL_DRIVE,
    _band_phase,
    compiled_link_step,
    first_failure,
    link_coefficients,
    link_step,
    parked,
    within_bounds,
)
from gaintune.sim.runner import simulate
from gaintune.sim.scenario import load_scenario
from tests.conftest import SCENARIOS

H_S = 1e-3
INERTIA = 0.35  # kg m^2
COULOMB_NM, VISCOUS_NM_S = 2.0, 0.8
LINK = link_coefficients(INERTIA, VISCOUS_NM_S, H_S)
DECAY = VISCOUS_NM_S / INERTIA  # 1/s

GAIN = two_mass(H_S).dc_gain  # eq. (26)'s J_L / (J_L + J_M)


@nb.njit
def link_step_in_a_kernel(
    q: np.ndarray, v: np.ndarray, net: np.ndarray, drive: np.ndarray, h: float, coulomb: float
) -> tuple[np.ndarray, np.ndarray]:
    """`link_step` compiled, lane by lane; `drive` (5, lanes), each lane's
    `drive_ripple`."""
    q_out, v_out = np.empty_like(q), np.empty_like(v)
    for i in range(v.size):
        lane_drive = (drive[0, i], drive[1, i], drive[2, i], drive[3, i], drive[4, i])
        q_out[i], v_out[i] = compiled_link_step(
            q[i], v[i], net[i], 0.0, (LINK[0], LINK[1], LINK[2], LINK[3], LINK[4]), h,
            coulomb, lane_drive,
        )  # fmt: skip
    return q_out, v_out


def steps(q: float, v: float, net_nm: float, n: int) -> tuple[float, float]:
    for _ in range(n):
        q, v = link_step(q, v, net_nm, 0.0, LINK, H_S, COULOMB_NM, STILL_DRIVE)
    return float(q), float(v)


def test_the_compiled_and_the_array_link_step_agree_to_the_bit() -> None:
    rng = np.random.default_rng(0)
    v = np.concatenate([rng.normal(0.0, 0.05, 500), [0.0, -0.0, 1e-12, -1e-12, 0.0]])
    net = np.concatenate([rng.normal(0.0, 3.0, 500), [COULOMB_NM, -COULOMB_NM, 0.0, 2.0001, 0.0]])
    q = rng.normal(0.0, 1.0, v.size)
    arrays = link_step(q, v, net, 0.0 * net, LINK, H_S, COULOMB_NM, STILL_DRIVE)
    still = np.zeros((len(STILL_DRIVE), v.size))  # `STILL_DRIVE` in every lane
    compiled = link_step_in_a_kernel(q, v, net, still, H_S, COULOMB_NM)
    np.testing.assert_array_equal(compiled[0], arrays[0])
    np.testing.assert_array_equal(compiled[1], arrays[1])
    stopped = (arrays[1] == 0.0) & (v != 0.0)
    assert stopped.any() and (arrays[1] != 0.0).any()  # both stick and slip were hit


def test_a_held_torque_from_rest_gives_the_exact_viscous_response() -> None:
    """D v' = tau - c - b v from rest: v = (tau - c)/b (1 - exp(-a t)) and its integral,
    to rounding (the step is exact for a held torque), and below c no motion at all."""
    assert steps(0.3, 0.0, 0.99 * COULOMB_NM, 2000) == (0.3, 0.0)
    tau, n = 3.0 * COULOMB_NM, 500
    q, v = steps(0.0, 0.0, tau, n)
    t = n * H_S
    terminal = (tau - COULOMB_NM) / VISCOUS_NM_S
    assert v == pytest.approx(terminal * -np.expm1(-DECAY * t), rel=1e-12)
    assert q == pytest.approx(terminal * (t + np.expm1(-DECAY * t) / DECAY), rel=1e-11)


def test_a_reversal_stops_at_the_analytic_instant_then_sticks_or_breaks_away() -> None:
    """Sliding forwards at v0 under a backward torque: the link stops within the step at
    t* = ln(1 - a v0 / w) / a (w = (tau - c) / D, its deceleration) and stays (|tau| < c)
    or breaks away backwards for the rest of the step (|tau| > c), as the piecewise
    solution of eq. (27) says."""
    v0 = 0.2 * H_S * (0.5 * COULOMB_NM) / INERTIA  # stops a fifth of the way into the step
    for tau in (-0.5 * COULOMB_NM, -3.0 * COULOMB_NM):
        accel = (tau - COULOMB_NM) / INERTIA  # while it still slides forwards
        t_stop = np.log1p(-DECAY * v0 / accel) / DECAY
        p1 = -np.expm1(-DECAY * t_stop) / DECAY
        q_stop = p1 * v0 + (t_stop - p1) / DECAY * accel
        rest = H_S - t_stop
        away = (tau + COULOMB_NM) / INERTIA if tau < -COULOMB_NM else 0.0
        r1 = -np.expm1(-DECAY * rest) / DECAY
        q, v = link_step(0.0, v0, tau, 0.0, LINK, H_S, COULOMB_NM, STILL_DRIVE)
        assert v == pytest.approx(r1 * away, rel=1e-9, abs=1e-15)
        assert q == pytest.approx(q_stop + (rest - r1) / DECAY * away, rel=1e-9)
        assert 0.0 < t_stop < H_S


def test_the_guard_parks_a_failed_run_and_keeps_its_first_failure_step() -> None:
    ok = within_bounds(np.array([0.1, 2.0, 0.1]), np.array([1.0, 1.0, 90.0]), 1.0, 50.0)
    np.testing.assert_array_equal(ok, [True, False, False])
    fail = first_failure(np.array([-1, -1, 7]), ok, 12)
    np.testing.assert_array_equal(fail, [-1, 12, 7])  # the earlier failure stays
    np.testing.assert_array_equal(parked(ok, np.array([0.3, 5.0, 9.0]), 0.0), [0.3, 0.0, 0.0])


def test_a_diverging_run_fails_at_the_same_step_in_both_modes() -> None:
    """A velocity bound the step response must cross (0.5 rad/s): the run fails partway
    through the rise, at the same control step in the joint kernel and the arm loop."""
    joint = load_scenario(SCENARIOS / "paper_nominal_square.yaml").replace(duration_s=1.0)
    bounds = joint.metrics.model_copy(update={"divergence_velocity_rad_s": 0.5})
    joint = joint.replace(metrics=bounds)
    arm = joint.replace(mode="arm", joints=["elbow_joint"])
    gains = {"kp": [2000.0, 20000.0], "kd": [50.0, 300.0]}
    j, a = simulate(joint, "pid", gains), simulate(arm, "pid", gains)
    assert not j.success.any() and j.message == a.message, (j.message, a.message)
    assert all(
        m.startswith("diverged at t = ") and m != "diverged at t = 0.000 s" for m in j.message
    )


def test_the_compiled_and_the_array_band_agree_to_the_bit() -> None:
    """Lanes within a ringing drive's swing (creeping, crossing out), stuck under too small
    a ripple, and beyond the swing: the two modes' steps are the same arithmetic."""
    rng = np.random.default_rng(1)
    n = 4000
    command = rng.normal(0.0, 3.0, n)
    before = (command + rng.normal(0.0, 10.0, n), rng.normal(0.0, 3e5, n))
    act = two_mass(H_S).packed()
    _, _, x1, x2 = actuator_step(act, before[0], before[1], command)
    drive = np.array(drive_ripple(act, command, before, (x1, x2)))
    swing = drive[1] / INERTIA
    v = drive[2] / INERTIA + swing * rng.uniform(-2.0, 2.0, n)  # a mean inside and outside
    net = GAIN * command + rng.normal(0.0, 1.0, n)
    q = rng.normal(0.0, 1.0, n)
    arrays = link_step(q, v, net, 0.0 * net, LINK, H_S, COULOMB_NM, tuple(drive))
    compiled = link_step_in_a_kernel(q, v, net, drive, H_S, COULOMB_NM)
    np.testing.assert_array_equal(compiled[0], arrays[0])
    np.testing.assert_array_equal(compiled[1], arrays[1])
    in_band = _band_phase(v, net, LINK, H_S, COULOMB_NM, tuple(drive))[0]
    assert 0.2 < in_band.mean() < 0.8  # both sides of the swing were hit
