"""The plant's update written once (`sim.physics`): its compiled form (the joint kernel)
and its NumPy form (the arm loop) agree to the bit, against analytic friction, and the
divergence guard fails a run at the same step in both modes."""

from __future__ import annotations

import numba as nb
import numpy as np
import pytest

from gaintune.sim.controllers._laws import jit_inline
from gaintune.sim.physics import first_failure, friction_step, parked, within_bounds
from gaintune.sim.runner import simulate
from gaintune.sim.scenario import load_scenario
from tests.conftest import SCENARIOS

H_S = 1e-3
INERTIA = 0.35  # kg m^2
COULOMB_NM, VISCOUS_NM_S = 2.0, 0.8

compiled_friction = jit_inline(friction_step)


@nb.njit
def friction_in_a_kernel(
    v: np.ndarray, tau: np.ndarray, inertia: float, h: float, coulomb: float, viscous: float
) -> np.ndarray:
    out = np.empty_like(v)
    for i in range(v.size):
        out[i] = compiled_friction(v[i], tau[i], inertia, h, coulomb, viscous)
    return out


def test_the_compiled_and_the_array_friction_step_agree_to_the_bit() -> None:
    rng = np.random.default_rng(0)
    v = np.concatenate([rng.normal(0.0, 0.05, 500), [0.0, -0.0, 1e-12, -1e-12]])
    tau = np.concatenate([rng.normal(0.0, 3.0, 500), [COULOMB_NM, -COULOMB_NM, 0.0, 2.0001]])
    arrays = friction_step(v, tau, INERTIA, H_S, COULOMB_NM, VISCOUS_NM_S)
    compiled = friction_in_a_kernel(v, tau, INERTIA, H_S, COULOMB_NM, VISCOUS_NM_S)
    np.testing.assert_array_equal(compiled, arrays)
    assert np.any(arrays == 0.0) and np.any(arrays != 0.0)  # both stick and slip were hit


def test_friction_holds_below_breakaway_and_reaches_the_viscous_speed_above() -> None:
    """D v' = tau - c sgn(v) - b v from rest: below c the link never moves; above, it
    approaches (tau - c) / b with the time constant D / b (implicit Euler: from below)."""
    held = 0.0
    for _ in range(2000):
        held = friction_step(held, 0.99 * COULOMB_NM, INERTIA, H_S, COULOMB_NM, VISCOUS_NM_S)
    assert held == 0.0
    tau = 3.0 * COULOMB_NM
    v, t = 0.0, 0.0
    steady = (tau - COULOMB_NM) / VISCOUS_NM_S
    for _ in range(5000):
        v = friction_step(v, tau, INERTIA, H_S, COULOMB_NM, VISCOUS_NM_S)
        t += H_S
    analytic = steady * (1.0 - np.exp(-VISCOUS_NM_S * t / INERTIA))
    assert v == pytest.approx(analytic, rel=2e-3) and v < steady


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
