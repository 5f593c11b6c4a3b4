"""Full-arm mode against the joint mode, pinocchio's RNEA and energy conservation."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from gaintune.sim.arm import (
    ARM_SAMPLES_PER_THREAD,
    THREADS,
    arm_plant_of,
    dynamics_threads,
    physics_step,
)
from gaintune.sim.controllers import CONTROLLERS
from gaintune.sim.parallel import kernel_threads
from gaintune.sim.physics import STILL_DRIVE
from gaintune.sim.robot import load_model
from gaintune.sim.runner import simulate
from gaintune.sim.scenario import Scenario, load_scenario
from tests.conftest import SCENARIOS, VERTICAL_HOME


@pytest.mark.parametrize(
    ("controller", "delay_steps"), [*((c, 0) for c in CONTROLLERS), ("pid", 2), ("ladrc", 2)]
)
def test_one_moving_joint_reproduces_the_joint_mode(controller: str, delay_steps: int) -> None:
    """Disturbance, payload, two-mass actuator, noise, delay: the same trajectory.

    (Delay is checked with the continuous laws: DOSMC's sgn(s) and the stick-slip
    friction turn the 1e-9 differences of RNEA against the gravity table into 1e-5 rad
    late in a delayed run, with the same metrics.)"""
    joint = load_scenario(SCENARIOS / "paper_disturbance_step.yaml").replace(
        duration_s=3.0, control_delay_steps=delay_steps
    )
    arm = joint.replace(mode="arm", joints=["elbow_joint"])
    a, j = simulate(arm, controller, record=True), simulate(joint, controller, record=True)
    np.testing.assert_allclose(a.error_rad, j.error_rad, atol=1e-6)
    for key, value in j.sample().items():
        other = a.sample()[key]
        assert (other is None) == (value is None), key
        if value is not None:
            assert other == pytest.approx(value, rel=1e-4, abs=1e-6), key


def test_accelerations_satisfy_pinocchios_rnea() -> None:
    sc = Scenario(
        mode="arm",
        home=VERTICAL_HOME,
        duration_s=0.1,
        actuator="ideal",
        friction={"coulomb_nm": 0.0, "viscous_nm_s": 0.0},
    )
    plant = arm_plant_of(sc)
    rng = np.random.default_rng(0)
    q = rng.uniform(-1, 1, (5, 6))
    v = rng.uniform(-1, 1, (5, 6))
    tau = rng.uniform(-20, 20, (5, 6))
    accel = np.zeros((6, 5), order="F")
    h = 1e-4
    q_next, v_next = physics_step(
        plant, q, v, tau, np.zeros_like(tau), drive=STILL_DRIVE, i=0, h=h, accel=accel
    )
    model, _ = load_model("ur5")
    data = model.createData()
    midpoint = q + 0.5 * h * v  # the rigid body is evaluated at the step's midpoint angle
    for b in range(5):
        assert np.allclose(pin.rnea(model, data, midpoint[b], v[b], accel[:, b]), tau[b], atol=1e-9)
    # no friction: the acceleration held over the step, exactly integrated
    np.testing.assert_allclose(v_next, v + h * accel.T, rtol=1e-13)
    np.testing.assert_allclose(q_next, q + h * v + 0.5 * h * h * accel.T, rtol=1e-13)
    assert THREADS >= 1


def test_a_frictionless_unactuated_swing_conserves_energy() -> None:
    sc = Scenario(
        mode="arm",
        home=[0.0, -1.0, 0.5, -0.5, 0.3, 0.0],
        duration_s=0.1,
        actuator="ideal",
        friction={"coulomb_nm": 0.0, "viscous_nm_s": 0.0},
    )
    plant = arm_plant_of(sc)
    model, _ = load_model("ur5")
    data = model.createData()

    def energy(q: np.ndarray, v: np.ndarray) -> float:
        return float(
            pin.computeKineticEnergy(model, data, q, v) + pin.computePotentialEnergy(model, data, q)
        )

    q = np.tile(plant.initial_rad, (1, 1))
    v = np.zeros((1, 6))
    accel = np.zeros((6, 1), order="F")
    start = energy(q[0], v[0])
    h = 1e-4
    energies = []
    for i in range(10_000):  # 1 s of free swing under gravity
        q, v = physics_step(
            plant,
            q,
            v,
            np.zeros((1, 6)),
            np.zeros((1, 6)),
            drive=STILL_DRIVE,
            i=i,
            h=h,
            accel=accel,
        )
        energies.append(energy(q[0], v[0]))
    swing = max(abs(float(np.max(v))), abs(float(np.min(v))))
    assert swing > 1.0  # it really fell
    drift = np.max(np.abs(np.array(energies) - start))
    kinetic_scale = max(abs(e - start) for e in energies) + 1e-12
    assert drift < 0.02 * (abs(start) + 1.0), (drift, kinetic_scale)


def test_batched_arm_runs_equal_unbatched() -> None:
    sc = Scenario(
        mode="arm",
        home=VERTICAL_HOME,
        duration_s=0.5,
        joints=["shoulder_lift_joint", "elbow_joint"],
        reference={"kind": "step", "amplitude_rad": 0.2},
    )
    gains = {"kp": np.array([200.0, 400.0, 800.0]), "kd": np.array([20.0, 30.0, 40.0])}
    batch = simulate(sc, "pid", gains, record=True)
    for i in range(3):
        single = simulate(sc, "pid", {k: v[i : i + 1] for k, v in gains.items()}, record=True)
        assert batch.joints is not None and single.joints is not None
        for name in ("shoulder_lift_joint", "elbow_joint"):
            np.testing.assert_array_equal(
                single.joints[name].error_rad[0], batch.joints[name].error_rad[i]
            )


def test_the_dynamics_threads_change_no_result(monkeypatch: pytest.MonkeyPatch) -> None:
    """A few samples are one thread's work (`dynamics_threads`); the same batch spread
    over every thread of pinocchio's pool gives the same trajectories to the bit."""
    assert dynamics_threads(1) == 1
    assert dynamics_threads(THREADS * ARM_SAMPLES_PER_THREAD) == min(THREADS, kernel_threads())
    sc = Scenario(mode="arm", home=VERTICAL_HOME, duration_s=0.2, joints=["elbow_joint"])
    gains = {"kp": np.array([200.0, 400.0, 800.0])}
    alone = simulate(sc, "pid", gains, record=True)
    monkeypatch.setattr("gaintune.sim.arm.ARM_SAMPLES_PER_THREAD", 1)
    spread = simulate(sc, "pid", gains, record=True)
    assert alone.error_rad is not None and spread.error_rad is not None
    np.testing.assert_array_equal(alone.error_rad, spread.error_rad)


def test_fixed_gains_drive_their_joint_and_the_objective_counts_the_others() -> None:
    moving = {
        "mode": "arm",
        "home": VERTICAL_HOME,
        "duration_s": 0.5,
        "joints": ["shoulder_lift_joint", "elbow_joint"],
        "reference": {"kind": "step", "amplitude_rad": 0.2},
    }
    shoulder = {"kp": 3000.0, "kd": 200.0}
    fixed = Scenario.model_validate({**moving, "fixed_gains": {"shoulder_lift_joint": shoulder}})
    shared = Scenario.model_validate(moving)
    # simulated gains equal to the fixed ones: bit-identical to one shared gain set
    same = simulate(fixed, "pid", shoulder, record=True)
    reference = simulate(shared, "pid", shoulder, record=True)
    assert same.joints is not None and reference.joints is not None
    np.testing.assert_array_equal(
        same.joints["shoulder_lift_joint"].error_rad,
        reference.joints["shoulder_lift_joint"].error_rad,
    )
    # other simulated gains: the shoulder still runs its fixed ones, the elbow does not
    other = simulate(fixed, "pid", {"kp": 300.0}, record=True)
    changed = simulate(shared, "pid", {"kp": 300.0}, record=True)
    assert other.joints is not None and changed.joints is not None
    assert not np.array_equal(
        other.joints["elbow_joint"].error_rad, same.joints["elbow_joint"].error_rad
    )
    assert not np.array_equal(
        other.joints["shoulder_lift_joint"].error_rad,
        changed.joints["shoulder_lift_joint"].error_rad,
    )
    assert other.objective[0] == pytest.approx(other.joints["elbow_joint"].objective[0])


def test_arm_fields_need_arm_mode() -> None:
    from gaintune.sim.scenario import ScenarioError, scenario_from_mapping

    with pytest.raises(ScenarioError, match="need mode: arm"):
        scenario_from_mapping({"joints": ["elbow_joint"]})
    with pytest.raises(ScenarioError, match="not one of the moving joints"):
        scenario_from_mapping(
            {
                "mode": "arm",
                "joints": ["elbow_joint"],
                "fixed_gains": {"wrist_1_joint": {"kp": 1.0}},
            }
        )


def test_tuning_in_arm_mode_tunes_one_joint_with_the_other_fixed() -> None:
    from gaintune.tuner.best_gains import best_gain_document
    from gaintune.tuner.spec import TuneSpec
    from gaintune.tuner.tuning import run_tuning

    sc = Scenario(
        mode="arm",
        home=VERTICAL_HOME,
        duration_s=0.6,
        joints=["shoulder_lift_joint", "elbow_joint"],
        fixed_gains={"shoulder_lift_joint": {"kp": 3000.0, "kd": 200.0}},
        reference={"kind": "step", "amplitude_rad": 0.2},
        noise=None,
    )
    result = run_tuning(TuneSpec("pid", (sc,), particles=8, iterations=3, seed=2))
    defaults = simulate(sc, "pid").objective[0]
    assert result.best_objective < defaults
    gains = best_gain_document(result)["gains"]
    assert gains["elbow_joint"] == result.best_gains
    assert gains["shoulder_lift_joint"]["kp"] == 3000.0
