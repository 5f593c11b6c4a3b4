"""Trajectory references as joint_trajectory_controller interpolates them, their tracking
metrics, and ros2_pid following one."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml
from scipy.interpolate import CubicHermiteSpline

from gaintune.cli import main
from gaintune.sim.runner import simulate
from gaintune.sim.scenario import Scenario, ScenarioError, scenario_from_mapping
from gaintune.sim.tracking import path_metrics
from gaintune.sim.trajectory import Goal, Waypoints, sample_waypoints
from tests.conftest import ROOT
from tests.test_ros2_control import JTC, check_types

T = np.linspace(0.0, 2.0, 2001)  # 1 ms grid


def hermite_by_solving(
    t0: float, t1: float, ends: list[list[float]], t: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The polynomial matching each end's derivatives [p, v(, a)], found by solving the
    linear system of its coefficients (independent of scipy and of the JTC's formulas)."""
    m = len(ends[0])
    degree = 2 * m - 1
    rows, rhs = [], []
    for tau, values in ((0.0, ends[0]), (t1 - t0, ends[1])):
        for order in range(m):
            row = [0.0] * (degree + 1)
            for power in range(order, degree + 1):
                factor = float(np.prod(np.arange(power - order + 1, power + 1)))
                row[power] = factor * tau ** (power - order)
            rows.append(row)
            rhs.append(values[order])
    c = np.linalg.solve(np.array(rows), np.array(rhs))
    poly = np.polynomial.Polynomial(c)
    tau = t - t0
    return poly(tau), poly.deriv(1)(tau), poly.deriv(2)(tau)


def test_cubic_between_two_waypoints_is_the_hermite_cubic() -> None:
    points = Waypoints(np.array([0.0, 0.8]), np.array([0.1, 0.6]), np.array([0.4, -0.2]))
    position, velocity, acceleration = sample_waypoints(points, T)
    inside = T < 0.8
    p, v, a = hermite_by_solving(0.0, 0.8, [[0.1, 0.4], [0.6, -0.2]], T[inside])
    np.testing.assert_allclose(position[inside], p, atol=1e-12)
    np.testing.assert_allclose(velocity[inside], v, atol=1e-12)
    np.testing.assert_allclose(acceleration[inside], a, atol=1e-10)
    # from the goal on: the last waypoint held, with its velocity (the JTC's)
    assert np.all(position[~inside] == 0.6) and np.all(velocity[~inside] == -0.2)
    assert np.all(acceleration[~inside] == 0.0)


def test_cubic_through_several_waypoints_matches_scipy_hermite_and_is_c1() -> None:
    times = np.array([0.0, 0.3, 0.7, 1.2])
    positions = np.array([0.0, 0.4, 0.1, 0.9])
    velocities = np.array([0.0, 1.0, -0.5, 0.0])
    position, velocity, _ = sample_waypoints(Waypoints(times, positions, velocities), T)
    reference = CubicHermiteSpline(times, positions, velocities)
    inside = T < times[-1]
    np.testing.assert_allclose(position[inside], reference(T[inside]), atol=1e-12)
    np.testing.assert_allclose(velocity[inside], reference(T[inside], 1), atol=1e-11)
    eps = 1e-9
    for t_i, p_i, v_i in zip(times[1:-1], positions[1:-1], velocities[1:-1], strict=True):
        left = sample_waypoints(Waypoints(times, positions, velocities), np.array([t_i - eps]))
        right = sample_waypoints(Waypoints(times, positions, velocities), np.array([t_i]))
        assert left[0][0] == pytest.approx(p_i, abs=1e-8) and right[0][0] == pytest.approx(p_i)
        assert left[1][0] == pytest.approx(v_i, abs=1e-7) and right[1][0] == pytest.approx(v_i)


def test_quintic_matches_accelerations_and_is_c2_at_waypoints() -> None:
    times = np.array([0.0, 0.5, 1.0])
    positions, velocities = np.array([0.0, 0.5, 1.0]), np.array([0.0, 1.5, 0.0])
    accelerations = np.array([0.0, 2.0, 0.0])
    points = Waypoints(times, positions, velocities, accelerations)
    at_waypoints = sample_waypoints(points, times)
    np.testing.assert_allclose(at_waypoints[2], accelerations, atol=1e-9)
    left = sample_waypoints(points, times[1:] - 1e-9)
    np.testing.assert_allclose(left[0], positions[1:], atol=1e-8)
    np.testing.assert_allclose(left[1], velocities[1:], atol=1e-7)
    np.testing.assert_allclose(left[2], accelerations[1:], atol=1e-5)
    first = T < 0.5
    ends = [[0.0, 0.0, 0.0], [0.5, 1.5, 2.0]]
    p, v, a = hermite_by_solving(0.0, 0.5, ends, T[first])
    got = sample_waypoints(points, T[first])
    np.testing.assert_allclose(got[0], p, atol=1e-12)
    np.testing.assert_allclose(got[1], v, atol=1e-11)
    np.testing.assert_allclose(got[2], a, atol=1e-9)


def test_positions_only_is_linear_with_the_segments_slope() -> None:
    points = Waypoints(np.array([0.0, 0.5, 1.0]), np.array([0.0, 0.5, 0.25]))
    position, velocity, acceleration = sample_waypoints(points, T)
    assert position[250] == pytest.approx(0.25)
    assert np.allclose(velocity[T < 0.5], 1.0) and np.allclose(velocity[(T >= 0.5) & (T < 1)], -0.5)
    assert np.all(acceleration == 0.0)
    assert np.all(velocity[T >= 1.0] == 0.0) and np.all(position[T >= 1.0] == 0.25)


def test_a_first_waypoint_after_the_start_is_reached_from_rest() -> None:
    """The JTC's point before the trajectory: at rest where the joint starts."""
    points = Waypoints(np.array([0.4, 1.0]), np.array([0.2, 0.8]), np.array([0.5, 0.0]))
    position, velocity, _ = sample_waypoints(points, T)
    assert position[0] == 0.2 and velocity[0] == 0.0
    assert position[400] == pytest.approx(0.2) and velocity[400] == pytest.approx(0.5)
    p, v, _ = hermite_by_solving(0.0, 0.4, [[0.2, 0.0], [0.2, 0.5]], T[:400])
    np.testing.assert_allclose(position[:400], p, atol=1e-12)
    np.testing.assert_allclose(velocity[:400], v, atol=1e-11)


def test_tracking_metrics_of_a_known_error() -> None:
    t = np.arange(8) * 0.1
    error = np.array([[0.0, 0.02, -0.04, 0.01, 0.003, -0.002, 0.0005, 0.0]])
    m = path_metrics(t, error, Goal(step=3, tolerance_rad=0.001))
    assert m["path_max_error_deg"][0] == pytest.approx(np.degrees(0.04))
    rms = np.sqrt((0.02**2 + 0.04**2 + 0.01**2) / 4)
    assert m["path_rms_error_deg"][0] == pytest.approx(np.degrees(rms))
    assert m["goal_error_deg"][0] == pytest.approx(np.degrees(0.01))
    # last sample outside 0.001 is step 5 (|-0.002|): settled from step 6, 0.3 s after the goal
    assert m["goal_settling_time_s"][0] == pytest.approx(0.3)
    never = path_metrics(t, np.full((1, 8), 0.01), Goal(3, 0.001))
    inside = path_metrics(t, np.full((1, 8), 0.0005), Goal(3, 0.001))
    assert np.isnan(never["goal_settling_time_s"][0]) and inside["goal_settling_time_s"][0] == 0
    assert all(np.isnan(v[0]) for v in path_metrics(t, error, None).values())


TRAJECTORY = {
    "kind": "trajectory",
    "waypoints": [
        {"time_s": 0.0, "position_rad": 0.0, "velocity_rad_s": 0.5},
        {"time_s": 0.4, "position_rad": 0.3, "velocity_rad_s": 0.0},
    ],
    "goal_tolerance_rad": 0.002,
}


def pan_scenario(**changes: object) -> Scenario:
    return Scenario(
        joint="shoulder_pan_joint",
        duration_s=0.8,
        reference=TRAJECTORY,
        noise=None,
        friction={"feedforward_fraction": 0.0},
        **changes,
    )


def test_the_run_scores_the_path_from_its_recording_and_keeps_only_what_was_asked() -> None:
    scenario = pan_scenario()
    gains = {"p": [4000.0, 20000.0], "i": [0.0, 0.0], "d": [80.0, 200.0]}
    full = simulate(scenario, "ros2_pid", gains, record=True)
    one = simulate(scenario, "ros2_pid", gains, record=[1])
    bare = simulate(scenario, "ros2_pid", gains)
    assert full.error_rad is not None and one.error_rad is not None and bare.error_rad is None
    assert one.error_rad.shape == (1, 800) and list(one.recorded) == [1]
    np.testing.assert_array_equal(one.error_rad[0], full.error_rad[1])
    goal = Goal(400, 0.002)
    expected = path_metrics(full.time_s, full.error_rad, goal)
    for key, values in expected.items():
        np.testing.assert_array_equal(bare.metrics[key], values)
    assert np.all(np.isfinite(bare.objective)) and bare.objective[1] < bare.objective[0]
    assert bare.metrics["path_max_error_deg"][1] < bare.metrics["path_max_error_deg"][0]


def test_ros2_pid_derivative_term_acts_on_the_trajectory_velocity() -> None:
    """At t = 0 the joint is at rest on the path, so the only error is the velocity's:
    the first command is d times the desired velocity, 0.5 rad/s."""
    run = simulate(pan_scenario(), "ros2_pid", {"p": 1000.0, "i": 0.0, "d": 40.0}, record=True)
    assert run.torque_nm is not None
    assert run.torque_nm[0, 0] == pytest.approx(40.0 * 0.5, rel=1e-6)


def test_step_scenarios_have_no_tracking_metrics() -> None:
    run = simulate(Scenario(duration_s=0.5, reference={"kind": "step"}), "ros2_pid")
    assert np.isnan(run.metrics["goal_error_deg"][0]) and np.isfinite(run.objective[0])


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"waypoints": [{"time_s": 0.5, "position_rad": 0}, {"time_s": 0.5, "position_rad": 1}]},
         "times must increase strictly"),
        ({"waypoints": [{"time_s": 0, "position_rad": 0, "velocity_rad_s": 0},
                        {"time_s": 0.3, "position_rad": 1}]},
         "velocity_rad_s for every waypoint or for none"),
        ({"waypoints": [{"time_s": 0, "position_rad": 0, "acceleration_rad_s2": 0},
                        {"time_s": 0.3, "position_rad": 1, "acceleration_rad_s2": 0}]},
         "accelerations need velocities"),
        ({"waypoints": [{"time_s": 0, "position_rad": 0}, {"time_s": 0.8, "position_rad": 1}]},
         "must come before the end of the run"),
    ],
)  # fmt: skip
def test_bad_trajectories_are_refused_naming_the_field(
    change: dict[str, object], message: str
) -> None:
    data = {"duration_s": 0.8, "reference": {**TRAJECTORY, **change}}
    with pytest.raises(ScenarioError, match=message) as refused:
        scenario_from_mapping(data, "s.yaml")
    assert "s.yaml: " in str(refused.value) and "reference" in str(refused.value)


def test_tune_a_trajectory_study_then_export_ros2_pid_with_i_zero(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The example study through the CLI as a user runs it: tune ros2_pid (i fixed at 0,
    a PD as the JTC's default), then a JTC parameter file that names and types every
    parameter as jazzy declares it, with i: 0 and the trajectory's goal tolerance."""
    best, exported = tmp_path / "best.yaml", tmp_path / "jtc.yaml"
    tune = ["tune", str(ROOT / "studies" / "examples" / "trajectory.yaml")]
    tune += ["--controller", "ros2_pid", "--iterations", "2", "--particles", "4"]
    assert main([*tune, "--out", str(best)]) == 0
    document = yaml.safe_load(best.read_text())
    metrics = document["scenarios"]["pan-quintic"]["metrics"]
    assert metrics["path_rms_error_deg"] > 0.0 and metrics["goal_error_deg"] is not None
    assert metrics["rise_time_s"] is None  # no step edge: no step metrics
    assert main(["export", str(best), "--format", "ros2_control", "--out", str(exported)]) == 0
    parameters = yaml.safe_load(exported.read_text())["joint_trajectory_controller"]
    parameters = parameters["ros__parameters"]
    gains = parameters["gains"]["shoulder_pan_joint"]
    check_types(gains, JTC["jazzy"]["gains"], "gains.shoulder_pan_joint")
    assert gains["i"] == 0.0 and gains["p"] > 0.0 and gains["d"] > 0.0
    assert gains["p"] == document["gains"]["shoulder_pan_joint"]["p"]
    assert parameters["constraints"]["shoulder_pan_joint"]["goal"] == 0.002
