"""The joint plant's discretisation against the continuous plant, in closed loop.

The continuous plant is `tests.continuous_plant`: scipy's DOP853 at rtol 1e-12 with the
stick-slip of eq. (27) as events, stepped period by period in place of the arm loop's
physics, so the same compiled PID (the project's) closes the loop around it. The joint
kernel at the default settings (one physics step per 1 ms period) must follow it within
1e-5 rad RMS (issue 24); it measures about 1e-7, where semi-implicit Euler was 2e-4.
"""

from __future__ import annotations

from unittest import mock

import numpy as np
import pytest

from gaintune.ident.excitation import plan_scenario, shape
from gaintune.sim import arm
from gaintune.sim.runner import simulate
from gaintune.sim.scenario import Scenario, load_scenario
from tests.conftest import SCENARIOS
from tests.continuous_plant import ContinuousPhysics
from tests.test_plant_effects import PD, pure_inertia

pytestmark = pytest.mark.slow  # a solve_ivp per control period: about 1 s per simulated s

MAX_RMS_RAD = 1e-6  # the issue asks 1e-5; tighter, with the measured 1e-7 well inside


def ideal(name: str, **changes: object) -> Scenario:
    """A paper scenario with the ideal actuator (the two-mass one is exact on its own:
    `tests/test_plant.py`), on the default physics grid."""
    return load_scenario(SCENARIOS / name).replace(actuator="ideal", **changes)


def excitation_plan() -> Scenario:
    base = ideal("paper_nominal_sine.yaml", duration_s=2.0, noise=None)
    t = np.arange(base.n_steps) * base.step_s
    return plan_scenario(base, 0.2 * shape("multisine", t, (0.5, 8.0), seed=2))


def stick_slip() -> Scenario:
    """A slow, small sine under a soft PD: at each reversal the joint stops and sticks
    until the command overcomes Coulomb friction again."""
    return ideal(
        "paper_nominal_sine.yaml",
        duration_s=2.0,
        noise=None,
        reference={"kind": "sine", "amplitude_rad": 0.01, "period_s": 1.0},
        friction={"feedforward_fraction": 0.0},
    )


def both_ways(
    scenario: Scenario, gains: dict[str, float]
) -> tuple[np.ndarray, np.ndarray, ContinuousPhysics]:
    """The joint kernel's angles and the continuous plant's, in the same closed loop."""
    discrete = simulate(scenario, "pid", gains, record=True).position_rad[0]
    as_arm = scenario.replace(mode="arm", joints=[scenario.joint])
    physics = ContinuousPhysics(as_arm)
    with mock.patch.object(arm, "physics_step", physics):
        continuous = simulate(as_arm, "pid", gains, record=True).position_rad[0]
    return np.asarray(discrete, dtype=float), np.asarray(continuous, dtype=float), physics


def rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(x * x)))


@pytest.mark.parametrize(
    "scenario",
    [
        pytest.param(ideal("paper_nominal_square.yaml", duration_s=1.5), id="nominal-step"),
        pytest.param(ideal("paper_disturbance_step.yaml", duration_s=2.5), id="disturbance-step"),
        pytest.param(excitation_plan(), id="excitation-plan"),
    ],
)
def test_the_kernel_follows_the_continuous_plant(scenario: Scenario) -> None:
    discrete, continuous, _ = both_ways(scenario, {})
    assert np.ptp(continuous) > 0.05  # the joint really moved
    assert rms(discrete - continuous) <= MAX_RMS_RAD


def test_stick_slip_at_reversal_follows_the_continuous_plant() -> None:
    scenario = stick_slip()
    gains = {"kp": 400.0, "ki": 0.1, "kd": 5.0}
    discrete, continuous, physics = both_ways(scenario, gains)
    periods = scenario.n_steps
    assert 50 <= physics.stuck_periods <= periods - 500  # it stuck, and it moved
    assert rms(discrete - continuous) <= MAX_RMS_RAD


def test_an_encoder_limit_cycle_has_the_continuous_plants_steady_error() -> None:
    """A stiff PD reading whole counts of 4096 per revolution hovers near a count boundary
    (`tests/test_plant_effects.py`): the hover's mean error is a property of the limit
    cycle, which semi-implicit Euler moved by 2.5 % (0.02710 deg against 0.02644)."""
    scenario = pure_inertia(encoder_counts_per_rev=4096)
    stiff = {**PD, "kp": 1e4, "kd": 300.0}
    as_arm = scenario.replace(mode="arm", joints=[scenario.joint])
    with mock.patch.object(arm, "physics_step", ContinuousPhysics(as_arm)):
        continuous = simulate(as_arm, "pid", stiff).metrics["steady_state_error_deg"][0]
    discrete = simulate(scenario, "pid", stiff).metrics["steady_state_error_deg"][0]
    assert discrete == pytest.approx(continuous, rel=1e-4)
