"""The torque budget of a scenario."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from gaintune.sim.feasibility import torque_budget
from gaintune.sim.robot import load_model
from gaintune.sim.scenario import load_scenario
from tests.conftest import SCENARIOS


def test_two_mass_dc_gain_and_a_static_load() -> None:
    sc = load_scenario(SCENARIOS / "paper_disturbance_step.yaml").replace(
        reference={"kind": "step", "amplitude_rad": 0.0},
        payload=None,
        external_disturbance={
            "sine_nm": 0.0,
            "triangle_nm": 0.0,
            "offset_nm": 6.0,
            "t0_s": 0.0,
            "t1_s": 0.0,
        },
    )
    budget = torque_budget(sc)
    assert budget.actuator_dc_gain == pytest.approx(3.13 / (3.13 + 1.88), rel=1e-6)
    # at rest at home: no friction, the 6 Nm offset plus gravity (pinocchio's own)
    model, _ = load_model("ur5")
    gravity = pin.computeGeneralizedGravity(model, model.createData(), np.array(sc.home))[2]
    assert budget.peak_link_nm == pytest.approx(abs(6.0 + gravity), abs=1e-3)
    assert budget.peak_command_nm == pytest.approx(budget.peak_link_nm / budget.actuator_dc_gain)
    assert budget.feasible
    ideal = torque_budget(sc.replace(actuator="ideal"))
    assert ideal.actuator_dc_gain == pytest.approx(1.0)


def test_the_paper_disturbance_sine_exceeds_the_rating() -> None:
    budget = torque_budget(load_scenario(SCENARIOS / "paper_disturbance_sine.yaml"))
    assert not budget.feasible and budget.time_above_limit_fraction > 0.01
    # on any arm: joint 3's friction at the sine's peak rate 0.2 pi rad/s, eq. (27), plus
    # d1's peak, eq. (28), against the 30 Nm rating through the DC gain of 0.625
    friction_at_peak_rate = 2.775 + 9.6565 * 0.2 * np.pi
    assert budget.peak_friction_and_d1_nm > 30.0 * budget.actuator_dc_gain
    assert budget.peak_friction_and_d1_nm == pytest.approx(friction_at_peak_rate + 15.0, abs=2.0)
    assert torque_budget(load_scenario(SCENARIOS / "paper_disturbance_step.yaml")).feasible
