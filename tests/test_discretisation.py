"""The joint plant's discretisation against the continuous plant, in closed loop.

The continuous plant is `tests.continuous_plant`: scipy's DOP853 at rtol 1e-12 with the
stick-slip of eq. (27) as events, stepped period by period in place of the arm loop's
physics, so the same compiled PID (the project's) closes the loop around it. The joint
kernel at the default settings (one physics step per 1 ms period) must follow it within
1e-5 rad RMS (issue 24); it measures about 1e-7, where semi-implicit Euler was 2e-4.

With the paper's two-mass actuator (eq. (26), the default) the oracle is
`tests.continuous_two_mass`: the drive in closed form and the link by a fine fixed-step
RK4 with the stick-slip events located by bisection, checked here against scipy's with
the ideal actuator and against itself at half the step. There the kernel's step, with
the drive ripple's averaged friction (`sim.physics._band_phase`: a link within the
ripple's swing creeps at the dither law), must follow it within the issue's 1e-5 on the
paper's steps and an identification plan (measured 6.6e-6, 1.8e-6, 3.8e-6); the same
plan with the laws' friction feedforward is a strict expected failure, its reason below.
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
from tests.continuous_two_mass import TwoMassPhysics, passing_command
from tests.test_plant_effects import PD, pure_inertia

pytestmark = pytest.mark.slow  # a solve_ivp per control period: about 1 s per simulated s

MAX_RMS_RAD = 1e-6  # the issue asks 1e-5; tighter, with the measured 1e-7 well inside
MAX_RMS_TWO_MASS_RAD = 1e-5  # the issue's, at the default settings with the two-mass drive
TWO_MASS_SUBSTEPS = 1000  # the oracle's RK4 steps per period (1 us, 110 per ripple cycle)
STICK_SLIP_GAINS = {"kp": 400.0, "ki": 0.1, "kd": 5.0}
# the same stick-slip through the drive's DC gain of 0.625 (eq. (26)): 400 would not move it
STICK_SLIP_TWO_MASS_GAINS = {"kp": 700.0, "ki": 0.1, "kd": 5.0}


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
    discrete, continuous, physics = both_ways(scenario, STICK_SLIP_GAINS)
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


def two_mass(name: str, **changes: object) -> Scenario:
    """A paper scenario as it is: the two-mass actuator of eq. (26), one physics step a
    period."""
    scenario = load_scenario(SCENARIOS / name).replace(**changes)
    assert scenario.actuator == "two_mass" and scenario.physics_substeps == 1
    return scenario


def with_the_drive(
    scenario: Scenario,
    gains: dict[str, float],
    substeps: int = TWO_MASS_SUBSTEPS,
    controller: str = "pid",
) -> tuple[np.ndarray, TwoMassPhysics]:
    """The continuous joint and drive (`tests.continuous_two_mass`) in the project's loop."""
    as_arm = scenario.replace(mode="arm", joints=[scenario.joint])
    physics = TwoMassPhysics(as_arm, substeps=substeps)
    with (
        mock.patch.object(arm, "physics_step", physics),
        mock.patch.object(arm, "actuator_step", passing_command),
    ):
        continuous = simulate(as_arm, controller, gains, record=True).position_rad[0]
    return np.asarray(continuous, dtype=float), physics


def kernel_angles(
    scenario: Scenario, gains: dict[str, float], controller: str = "pid"
) -> np.ndarray:
    run = simulate(scenario, controller, gains, record=True)
    return np.asarray(run.position_rad[0], dtype=float)


def test_the_fine_oracle_is_scipys_with_the_ideal_actuator() -> None:
    """With no ripple the fixed-step oracle and scipy's event-driven DOP853 are the same
    continuous plant: the stick-slip case, where every stop and breakaway is an event."""
    scenario = stick_slip()
    as_arm = scenario.replace(mode="arm", joints=[scenario.joint])
    with mock.patch.object(arm, "physics_step", ContinuousPhysics(as_arm)):
        scipys = simulate(as_arm, "pid", STICK_SLIP_GAINS, record=True).position_rad[0]
    fine, physics = with_the_drive(scenario, STICK_SLIP_GAINS)
    assert physics.stuck_periods > 500
    assert rms(fine - np.asarray(scipys, dtype=float)) <= 1e-9


def test_the_fine_oracle_has_converged_on_the_ripple() -> None:
    """Halving the oracle's step changes nothing that matters: the disturbance step, where
    the drive's ripple stops and restarts the link about 11000 times in 2.5 s."""
    scenario = two_mass("paper_disturbance_step.yaml", duration_s=2.5)
    fine, physics = with_the_drive(scenario, {})
    coarse, _ = with_the_drive(scenario, {}, substeps=TWO_MASS_SUBSTEPS // 2)
    assert physics.stops > 5000
    assert rms(fine - coarse) <= 1e-8


def identification_plan() -> Scenario:
    """The excitation plan as an identification log runs it: through the drive, and
    without friction feedforward (`studies/examples/identify`: the robot's PID has none)."""
    return excitation_plan().replace(actuator="two_mass", friction={"feedforward_fraction": 0.0})


@pytest.mark.parametrize(
    "scenario",
    [
        pytest.param(two_mass("paper_nominal_square.yaml", duration_s=1.5), id="nominal-step"),
        pytest.param(
            two_mass("paper_disturbance_step.yaml", duration_s=2.5), id="disturbance-step"
        ),
        pytest.param(identification_plan(), id="excitation-plan"),
        pytest.param(
            excitation_plan().replace(actuator="two_mass"),
            id="excitation-plan-with-feedforward",
            marks=pytest.mark.xfail(
                strict=True,
                reason=(
                    "4.47e-5 rad RMS: the law's friction feedforward f_c1 sgn(q') reads the"
                    " sign of a velocity the drive's ripple sets within its cycle where the"
                    " link creeps at a reversal (1e-5 to 1e-4 rad/s); a period-averaged step"
                    " cannot know it (100 physics sub-steps of the exact stick-slip step"
                    " still left 2.6e-5)"
                ),
            ),
        ),
    ],
)
def test_the_kernel_follows_the_continuous_plant_and_drive(scenario: Scenario) -> None:
    continuous, _ = with_the_drive(scenario, {})
    assert np.ptp(continuous) > 0.05
    assert rms(kernel_angles(scenario, {}) - continuous) <= MAX_RMS_TWO_MASS_RAD


def test_stick_slip_through_the_drive_follows_the_continuous_plant() -> None:
    scenario = stick_slip().replace(actuator="two_mass")
    continuous, physics = with_the_drive(scenario, STICK_SLIP_TWO_MASS_GAINS)
    assert 50 <= physics.stuck_periods <= scenario.n_steps - 500
    assert rms(kernel_angles(scenario, STICK_SLIP_TWO_MASS_GAINS) - continuous) <= (
        MAX_RMS_TWO_MASS_RAD
    )


@pytest.mark.xfail(
    strict=True,
    reason=(
        "3.6e-5 rad RMS (6.6e-5 over its last 0.5 s; 9.6e-5 with the stuck-only step"
        " before; 1.2e-7 with the ideal actuator, 4.1e-5 without friction feedforward):"
        " the dither law over-states the creep where the ripple, decaying, is no longer"
        " several times f_c1 (docs/architecture.md's table); scaling the creep by that"
        " table's ratio gave 2.3e-5 in an arm-mode prototype, not landed"
    ),
)
def test_dosmc_on_the_paper_s_nominal_square_follows_the_continuous_plant() -> None:
    """The paper's controller on its nominal square for 4 s, where the ripple-averaged
    step's relaxation is tested over many creeping periods (PID there: 4.1e-6)."""
    scenario = two_mass("paper_nominal_square.yaml", duration_s=4.0)
    continuous, _ = with_the_drive(scenario, {}, controller="dosmc")
    assert rms(kernel_angles(scenario, {}, "dosmc") - continuous) <= MAX_RMS_TWO_MASS_RAD
