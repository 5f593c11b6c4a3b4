"""The realism fields against analytic cases: actuator gain error, where the torque limit
applies (command or link, through eq. (26)'s DC gain), encoder quantisation and a
backlash between the joint and its encoder.

The plant is a pure inertia: the UR5's base joint (vertical axis: no gravity torque),
ideal actuator unless stated, no friction, no noise; the controller a PD (PID with no
integral: `i_clamp_nm` = 0, the derivative on the measured velocity unfiltered).
"""

from __future__ import annotations

import math

import pytest

from gaintune.sim.actuators import two_mass
from gaintune.sim.plant import joint_plant_of
from gaintune.sim.runner import simulate
from gaintune.sim.scenario import Scenario, ScenarioError, scenario_from_mapping

KP, KD = 1000.0, 100.0
PD = {"kp": KP, "kd": KD, "ki": 0.1, "i_clamp_nm": 0.0, "derivative_filter_s": 0.0}


def pure_inertia(**changes: object) -> Scenario:
    fields: dict[str, object] = {
        "name": "pure-inertia",
        "joint": "shoulder_pan_joint",
        "actuator": "ideal",
        "friction": {"coulomb_nm": 0.0, "viscous_nm_s": 0.0, "feedforward_fraction": 0.0},
        "noise": None,
        "reference": {"kind": "step", "amplitude_rad": 0.1, "start_s": 0.0},
        "duration_s": 3.0,
        "torque_limit_nm": 1e4,
    }
    return scenario_from_mapping({**fields, **changes})


def constant_torque(nm: float) -> dict[str, float]:
    """d1 of eq. (28) reduced to its offset, from t = 0."""
    return {"sine_nm": 0.0, "triangle_nm": 0.0, "offset_nm": nm, "t0_s": 0.0, "t1_s": 0.0}


def test_pure_inertia_has_no_gravity() -> None:
    plant = joint_plant_of(pure_inertia())
    assert abs(plant.gravity_nm).max() == 0.0


@pytest.mark.parametrize("gain", [0.5, 1.0, 2.0])
def test_actuator_gain_scales_the_delivered_torque(gain: float) -> None:
    """A PD holding a constant load d: at rest g kp e = d, so e = d / (g kp)."""
    load_nm = 5.0
    sc = pure_inertia(actuator_gain=gain, external_disturbance=constant_torque(load_nm))
    result = simulate(sc, "pid", PD)
    expected_deg = math.degrees(load_nm / (gain * KP))
    assert result.metrics["steady_state_error_deg"][0] == pytest.approx(expected_deg, rel=1e-5)


def test_torque_limit_at_the_link_passes_the_rated_torque_through_eq_26() -> None:
    """Rated 10 Nm against an 8 Nm load through the two-mass actuator (DC gain 0.625):
    limited on the command, the link gets at most 6.25 Nm and the joint is pushed away;
    limited at the link, the command may reach 16 Nm and the PD holds with
    0.625 kp e = 8 Nm."""
    gain = two_mass(1e-3).dc_gain
    assert gain == pytest.approx(3.13 / (3.13 + 1.88), rel=1e-9)
    load_nm, rated_nm = 8.0, 10.0
    at_link = simulate(
        pure_inertia(
            actuator="two_mass",
            torque_limit_nm=rated_nm,
            torque_limit_at="link",
            external_disturbance=constant_torque(load_nm),
        ),
        "pid",
        PD,
    )
    at_command = simulate(
        pure_inertia(
            actuator="two_mass",
            torque_limit_nm=rated_nm,
            external_disturbance=constant_torque(load_nm),
        ),
        "pid",
        PD,
    )
    holding_deg = math.degrees(load_nm / (gain * KP))
    assert at_link.metrics["steady_state_error_deg"][0] == pytest.approx(holding_deg, rel=1e-3)
    assert at_link.metrics["saturated_fraction"][0] < 0.2
    assert at_command.metrics["steady_state_error_deg"][0] > 50 * holding_deg
    assert at_command.metrics["saturated_fraction"][0] > 0.9
    plant = joint_plant_of(
        pure_inertia(actuator="two_mass", torque_limit_nm=rated_nm, torque_limit_at="link")
    )
    assert plant.inputs.tau_max_nm[0] == pytest.approx(rated_nm / gain, rel=1e-12)


def test_encoder_quantisation_parks_the_joint_on_the_count_boundary() -> None:
    """A stiff PD that reads whole counts cannot rest where the reference lies between
    two counts: its torque changes sign where the reading steps, so the joint hovers at
    the count boundary next to the reference; the error is the reference's distance to
    that boundary (about 0.31 counts of 1.53 mrad here). Only about: the hover is a limit
    cycle that is not centred on the boundary, and the continuous plant's error (scipy,
    `tests/continuous_plant.py`) is 0.02644 deg against the boundary's 0.02726, 3 % off;
    `tests/test_discretisation.py` holds the kernel to the continuous figure itself."""
    counts = 4096
    sc = pure_inertia(encoder_counts_per_rev=counts)
    count_rad = 2.0 * math.pi / counts
    assert sc.encoder_step_rad == count_rad
    target = float(joint_plant_of(sc).reference.position[-1])
    nearest = math.floor(target / count_rad + 0.5)
    boundary = (nearest + 0.5 if target > nearest * count_rad else nearest - 0.5) * count_rad
    stiff = {**PD, "kp": 1e4, "kd": 300.0}
    quantised = simulate(sc, "pid", stiff)
    exact = simulate(pure_inertia(), "pid", stiff)
    expected_deg = math.degrees(abs(target - boundary))
    assert quantised.metrics["steady_state_error_deg"][0] == pytest.approx(expected_deg, rel=0.04)
    assert quantised.metrics["max_steady_error_deg"][0] < math.degrees(count_rad)
    assert exact.metrics["steady_state_error_deg"][0] < 1e-3 * expected_deg


def test_encoder_and_gain_fields_are_validated() -> None:
    with pytest.raises(ScenarioError, match="encoder_counts_per_rev"):
        pure_inertia(encoder_counts_per_rev=2)
    with pytest.raises(ScenarioError, match="actuator_gain"):
        pure_inertia(actuator_gain=0.0)
    with pytest.raises(ScenarioError, match="torque_limit_at"):
        pure_inertia(torque_limit_at="motor")


@pytest.mark.parametrize("gap_rad", [0.004, 0.02])
def test_a_backlash_leaves_the_joint_half_its_gap_past_the_reading(gap_rad: float) -> None:
    """The play operator: the encoder stays where it is until the joint has moved half
    the gap past it, then is pushed along. An overdamped PD on a pure inertia (no
    reversal within a move) settles where the reading equals the reference, so the joint
    rests g/2 beyond it in the direction it came from: error r - q = -g/2 after the
    rise and +g/2 after the fall. Without the backlash the error vanishes."""
    square = {"kind": "square", "amplitude_rad": 0.1, "period_s": 4.0, "start_s": 0.0}
    stiff = {**PD, "kp": 1e4, "kd": 1000.0}
    n_half = 2000  # control periods per hold of the 4 s square wave at 1 kHz
    backlash = pure_inertia(reference=square, duration_s=4.0, backlash_rad=gap_rad)
    played = simulate(backlash, "pid", stiff, record=True)
    exact = simulate(pure_inertia(reference=square, duration_s=4.0), "pid", stiff, record=True)
    assert played.error_rad is not None and exact.error_rad is not None
    after_rise, after_fall = played.error_rad[0][n_half - 1], played.error_rad[0][-1]
    assert after_rise == pytest.approx(-0.5 * gap_rad, rel=1e-4)
    assert after_fall == pytest.approx(0.5 * gap_rad, rel=1e-4)
    assert max(abs(exact.error_rad[0][n_half - 1]), abs(exact.error_rad[0][-1])) < 1e-6


def test_backlash_is_validated_and_joint_mode_only() -> None:
    with pytest.raises(ScenarioError, match="backlash_rad"):
        pure_inertia(backlash_rad=-0.01)
    with pytest.raises(ScenarioError, match="backlash_rad: only in mode: joint"):
        scenario_from_mapping({"mode": "arm", "backlash_rad": 0.01})
