"""A run that starts running (`initial_state`): the controller's hidden states set to give
the command it was applying, the delay ring and the actuator holding it.

The oracle of a hold is pinocchio's own gravity: a joint started at an angle with the
command that carries gravity there (through the actuator's exact DC gain) must stay put,
while the same joint started at rest sags."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

from gaintune.ident.initial_state import INITIAL_COMMAND, initial_state_parameters
from gaintune.sim import actuators, robot
from gaintune.sim.actuators import actuator
from gaintune.sim.errors import InputError
from gaintune.sim.plant import initial_actuator_state
from gaintune.sim.runner import simulate
from gaintune.sim.scenario import Scenario, ScenarioError, scenario_from_mapping

HOLD_RAD = 0.25  # relative to home


def _held(actuator_name: str) -> Scenario:
    """A frictionless elbow held at home + HOLD_RAD for 1 s, two periods of delay."""
    return Scenario(
        duration_s=1.0,
        reference={"kind": "table", "position_rad": [HOLD_RAD] * 1000},
        noise=None,
        actuator=actuator_name,
        friction={"coulomb_nm": 0.0},
        control_delay_steps=2,
    )


def _gravity_nm(scenario: Scenario) -> float:
    """G_j at the held angle, from pinocchio's gravity of the whole configuration."""
    model, _ = robot.load_model(scenario.robot)
    jid = robot.joint_id(model, scenario.joint)
    q = robot.home_configuration(scenario.robot, scenario.home).copy()
    q[model.joints[jid].idx_q] += HOLD_RAD
    gravity = pin.computeGeneralizedGravity(model, model.createData(), q)
    return float(gravity[model.joints[jid].idx_v])


@pytest.mark.parametrize("actuator_name", ["ideal", "two_mass"])
@pytest.mark.parametrize("controller", ["pid", "ros2_pid", "ladrc"])
def test_a_running_start_with_the_gravity_command_holds_the_pose(
    controller: str, actuator_name: str
) -> None:
    scenario = _held(actuator_name)
    dc_gain = actuator(actuator_name, scenario.step_s).dc_gain
    command_nm = _gravity_nm(scenario) / dc_gain
    running = scenario.replace(initial_state={"angle_rad": HOLD_RAD, "command_nm": command_nm})
    held = simulate(running, controller, None, record=True).position_rad[0]
    assert np.max(np.abs(held - HOLD_RAD)) < 1e-7
    # from rest (integrator and observer empty, nothing in the ring) the joint sags
    at_rest = simulate(scenario, controller, None, record=True).position_rad[0]
    assert np.max(np.abs(at_rest - HOLD_RAD)) > 1e-3


def test_an_empty_initial_state_is_the_start_at_rest_bit_for_bit() -> None:
    scenario = Scenario(duration_s=0.5)
    for controller in ("pid", "dosmc"):
        plain = simulate(scenario, controller, None, record=True)
        empty = simulate(scenario.replace(initial_state={}), controller, None, record=True)
        assert np.array_equal(plain.position_rad, empty.position_rad)
        assert np.array_equal(plain.torque_nm, empty.torque_nm)


def test_a_controller_whose_state_has_a_history_cannot_start_running() -> None:
    scenario = _held("ideal").replace(initial_state={"command_nm": 1.0})
    refusal = r"initial_state\.command_nm: dosmc can only start at rest"
    with pytest.raises(InputError, match=refusal):
        simulate(scenario, "dosmc", None)


def test_arm_mode_starts_at_rest() -> None:
    with pytest.raises(ScenarioError, match="initial_state: only in mode: joint"):
        scenario_from_mapping({"mode": "arm", "initial_state": {"command_nm": 1.0}})


def test_a_command_beyond_the_joint_s_limit_is_refused() -> None:
    """The controller could not have applied it: its command is saturated at the limit."""
    scenario = _held("ideal").replace(initial_state={"command_nm": 1e308})
    with pytest.raises(InputError, match=r"initial_state\.command_nm: 1e\+308 Nm is beyond"):
        simulate(scenario, "pid", None)


def test_a_running_start_rings_the_drive_by_its_two_components() -> None:
    """x1 starts `ringing_nm` from its steady state and x1' = x2 at w times
    `ringing_quadrature_nm`, w the resonance of eq. (26) itself."""
    j_motor, j_load = actuators.J_MOTOR_KGM2, actuators.J_LOAD_KGM2
    resonance = math.sqrt(actuators.STIFFNESS_NM * (j_motor + j_load) / (j_motor * j_load))
    start = {"angle_rad": HOLD_RAD, "command_nm": 3.0}
    scenario = _held("two_mass")
    coefficients = actuator("two_mass", scenario.step_s)
    steady = initial_actuator_state(scenario.replace(initial_state=start), coefficients)
    ringing = {**start, "ringing_nm": 0.7, "ringing_quadrature_nm": -0.2}
    rung = initial_actuator_state(scenario.replace(initial_state=ringing), coefficients)
    assert rung[0] - steady[0] == pytest.approx(0.7, rel=1e-12)
    assert rung[1] - steady[1] == pytest.approx(-0.2 * resonance, rel=1e-9)


def test_the_drive_s_ringing_is_fitted_only_where_the_drive_rings() -> None:
    start = {"angle_rad": 0.0, "command_nm": 0.0}
    for name, expected in (("two_mass", True), ("ideal", False)):
        started = _held(name).replace(initial_state=start)
        names = {p.name for p in initial_state_parameters(started, 20.0)}
        assert ("initial_ringing" in names) is expected
        assert ("initial_ringing_quadrature" in names) is expected
        assert INITIAL_COMMAND in names


def test_a_ringing_start_needs_a_command_and_a_drive_that_rings() -> None:
    for name, start in (
        ("two_mass", {"angle_rad": 0.1, "ringing_nm": 0.5}),  # no command held
        ("ideal", {"angle_rad": 0.1, "command_nm": 1.0, "ringing_quadrature_nm": 0.5}),
    ):
        with pytest.raises(ScenarioError, match="ringing"):
            scenario_from_mapping({"actuator": name, "initial_state": start})
