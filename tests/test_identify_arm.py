"""Whole-arm identification (`gaintune.ident.arm`, `gaintune identify --arm`) against an
independent simulation of example-robot-data's UR5 (`tests.arm_sim`): perturbed
inertials, friction, PD tracking of a multi-sine, sensor noise."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from rosbags.highlevel import AnyReader
from typer.testing import CliRunner

from gaintune.cli import app
from gaintune.ident.arm import ArmFit, identify_arm
from gaintune.ident.arm.base import base_projection, regressor, standard_parameters
from gaintune.ident.arm.consistency import log_cholesky_of, standard_of
from gaintune.ident.arm.excitation import at_rest_coefficients, fourier_motion
from gaintune.ident.arm.output import calibrated_urdf
from gaintune.ident.arm.reading import read_arm_log
from gaintune.ident.arm.records import ArmLog
from gaintune.ident.arm.regression import SLIDING_RAD_S, sliding, stacked_regression
from gaintune.ident.log_records import LogError
from gaintune.ident.rosbag_plan import JOINT_TRAJECTORY, JOINT_TRAJECTORY_TOPIC
from gaintune.sim.robot import joint_drive, urdf_home
from gaintune.sim.scenario import UrdfRobot, load_scenario
from gaintune.sim.urdf import model_from_urdf
from tests.arm_sim import (
    COULOMB_NM,
    OFFSET_NM,
    TORQUE_NOISE_NM,
    UR5_URDF,
    VISCOUS_NM_S,
    ArmRun,
    perturbed,
    simulate_arm,
)
from tests.bags import write_arm_bag


def _ur5() -> pin.Model:
    return model_from_urdf(UR5_URDF.read_bytes(), "ur5")


def test_the_base_parameters_give_the_torques_of_the_standard_ones() -> None:
    """Y_b B theta = Y theta on motions the projection was not computed from, for
    inertials other than the URDF's, and B has the stacked regressor's rank."""
    model = perturbed(_ur5(), seed=3)
    projection = base_projection(model)
    data = model.createData()
    rng = np.random.default_rng(11)
    theta = standard_parameters(model)
    stacked = []
    for _ in range(50):
        q, v, a = rng.uniform(-3, 3, 6), rng.normal(size=6), rng.normal(size=6)
        y = regressor(model, data, q, v, a)
        stacked.append(y)
        tau = pin.rnea(model, data, q, v, a)
        np.testing.assert_allclose(
            y[:, projection.independent] @ (projection.matrix @ theta), tau, atol=1e-9
        )
    assert projection.rank == np.linalg.matrix_rank(np.vstack(stacked)) == 36


def test_log_cholesky_parameters_round_trip_to_the_body() -> None:
    """phi of a body gives back its 10 dynamic parameters (Rucker & Wensing 2022, eq. 9)."""
    theta = standard_parameters(perturbed(_ur5(), seed=5))
    phi = np.concatenate([log_cholesky_of(theta[10 * b : 10 * b + 10]) for b in range(6)])
    back, jacobian = standard_of(phi)
    np.testing.assert_allclose(back, theta, rtol=1e-6, atol=1e-8)
    step = 1e-6 * np.eye(phi.size)[7]
    numeric = (standard_of(phi + step)[0] - standard_of(phi - step)[0]) / 2e-6
    np.testing.assert_allclose(jacobian[:, 7], numeric, atol=1e-6)


def test_the_calibrated_urdf_holds_the_calibrated_bodies_and_friction() -> None:
    """Inertials and each joint's <dynamics friction damping> read back by pinocchio; a
    negative fitted Coulomb is written as 0."""
    model = perturbed(_ur5(), seed=9)
    names = list(model.names[1:])
    friction = {name: (0.5 + j, 0.1 * j) for j, name in enumerate(names)}
    friction[names[2]] = (-0.2, 1.0)
    written = calibrated_urdf(UR5_URDF.read_bytes(), model, friction=friction)
    assert b"<!DOCTYPE" not in written
    back = model_from_urdf(written, "calibrated")
    np.testing.assert_allclose(standard_parameters(back), standard_parameters(model), atol=1e-8)
    expected = [max(friction[name][0], 0.0) for name in names]
    np.testing.assert_allclose(back.friction, expected, rtol=1e-15)
    np.testing.assert_allclose(back.damping, [friction[name][1] for name in names], rtol=1e-15)


def _write_csv(path: Path, log: ArmLog, drop: str | None = None) -> Path:
    columns = {"t": log.time_s}
    for j, joint in enumerate(log.joints):
        columns[f"{joint}.q"] = log.position_rad[:, j]
        columns[f"{joint}.effort"] = log.effort_nm[:, j]
    columns.pop(drop or "", None)
    table = np.column_stack(list(columns.values()))
    np.savetxt(path, table, delimiter=",", header=",".join(columns), comments="", fmt="%.10g")
    return path


def _short_log() -> ArmLog:
    t = np.arange(1000) * 1e-3
    q = np.sin(np.outer(t, np.arange(1, 7)))
    return ArmLog("short", tuple(_ur5().names[1:]), t, q, np.cos(q))


def test_a_csv_without_a_joint_s_column_is_refused_naming_it(tmp_path: Path) -> None:
    log = _short_log()
    path = _write_csv(tmp_path / "arm.csv", log, drop="elbow_joint.effort")
    with pytest.raises(LogError, match="no column 'elbow_joint.effort'"):
        read_arm_log(path, log.joints)
    result = CliRunner().invoke(app, ["identify", "--arm", str(path), "--robot", str(UR5_URDF)])
    assert result.exit_code == 2
    assert "no column 'elbow_joint.effort'" in result.output
    assert result.output.strip().count("\n") == 0  # one line


def test_a_csv_log_reads_back_its_columns(tmp_path: Path) -> None:
    log = _short_log()
    back = read_arm_log(_write_csv(tmp_path / "arm.csv", log), log.joints)
    np.testing.assert_allclose(back.position_rad, log.position_rad, rtol=1e-9)
    np.testing.assert_allclose(back.effort_nm, log.effort_nm, rtol=1e-9)


@pytest.fixture(scope="module")
def run() -> ArmRun:
    return simulate_arm(duration_s=20.0, seed=7)


@pytest.fixture(scope="module")
def fit(run: ArmRun) -> ArmFit:
    return identify_arm(run.nominal, run.log)


def _determined(fit: ArmFit) -> list[int]:
    """The base parameters the log determines to 5 %: a 95 % interval within 5 % of the
    value."""
    return [
        i for i, v in enumerate(fit.base_ls.values()) if v.ci95_high - v.value < 0.05 * abs(v.value)
    ]


@pytest.mark.slow
def test_every_determined_base_parameter_is_recovered_within_5_percent(
    run: ArmRun, fit: ArmFit
) -> None:
    """The true arm's base parameters (its inertials through the same projection)
    against the least-squares ones, on a plant with exact Coulomb friction. This log
    determines 29 of the 36 to 5 % (95 % interval within 5 % of the value); measured: those
    29 at most 1.9 % off, 33 of the 36 within 5 %, and the three that are not (products
    of inertia of wrist_1 and wrist_3, 5.7-139 % off) undetermined and inside their
    intervals."""
    truth = fit.projection.matrix @ standard_parameters(run.true)
    fitted = np.array([v.value for v in fit.base_ls.values()])
    determined = _determined(fit)
    assert len(determined) >= 29
    error = np.abs(fitted - truth) / np.abs(truth)
    report = dict(zip(fit.projection.names, error.round(4), strict=True))
    assert error[determined].max() < 0.05, report
    assert np.sum(error < 0.05) >= 33, report
    for i, (v, t) in enumerate(zip(fit.base_ls.values(), truth, strict=True)):
        assert error[i] < 0.05 or v.ci95_low <= t <= v.ci95_high, fit.projection.names[i]
    consistent = np.abs(fit.base_consistent - truth) / np.abs(truth)
    assert consistent[determined].max() < 0.05


@pytest.mark.slow
def test_the_intervals_cover_the_true_base_parameters(run: ArmRun, fit: ArmFit) -> None:
    truth = fit.projection.matrix @ standard_parameters(run.true)
    inside = [
        v.ci95_low <= t <= v.ci95_high for v, t in zip(fit.base_ls.values(), truth, strict=True)
    ]
    assert np.mean(inside) >= 0.9  # 95 % intervals over 36 parameters


@pytest.mark.slow
def test_friction_is_recovered(fit: ArmFit) -> None:
    """Coulomb and viscous within 5 % (measured: 0.3 %) of the plant's exact Coulomb
    friction; the offset (a bias, often near zero) within 0.05 Nm, half the torque noise
    (measured: 0.018 Nm)."""
    for j, values in enumerate(fit.friction.values()):
        assert values["coulomb"].value == pytest.approx(COULOMB_NM[j], rel=0.05)
        assert values["viscous"].value == pytest.approx(VISCOUS_NM_S[j], rel=0.05)
        assert values["offset"].value == pytest.approx(OFFSET_NM[j], abs=0.05)


@pytest.mark.slow
def test_the_fitted_bodies_are_physical(fit: ArmFit) -> None:
    """Positive masses, inertia tensors within the triangle inequalities, M(q) positive
    definite on the log's poses."""
    for j in range(1, fit.model.njoints):
        body = fit.model.inertias[j]
        assert body.mass > 0.0
        principal = np.linalg.eigvalsh(body.inertia)
        assert principal.min() > 0.0
        assert principal[0] + principal[1] >= principal[2]
    assert fit.min_mass_eigenvalue > 0.0


@pytest.mark.slow
def test_the_held_out_torque_is_predicted_near_the_noise_floor(fit: ArmFit) -> None:
    """The last quarter's RMS prediction error, on the samples where the joint slides,
    against the simulated torque noise: at most 1.2x (the issue's target) on every joint;
    measured 1.00-1.19x, elbow_joint the highest (the true parameters give it 1.19x as
    well: the torque's content near the 25 Hz the prediction's states are low-passed to,
    which the friction's jumps excite)."""
    ratios = {j: v.rms_error_nm / TORQUE_NOISE_NM for j, v in fit.validation.items()}
    assert max(ratios.values()) <= 1.2, ratios
    # the estimated floor is the simulated noise, to 20 %: elbow_joint's is 16 % above
    # (0.116 Nm; the torque above 25 Hz holds that content too), the others within 4 %
    for v in fit.validation.values():
        assert v.noise_floor_nm == pytest.approx(TORQUE_NOISE_NM, rel=0.2)


def test_a_reversal_is_left_out_over_the_guard() -> None:
    """`sliding`: a joint's samples within the guard of one below SLIDING_RAD_S are out;
    the other joint, always fast, keeps every sample."""
    t = np.arange(1000) * 1e-3
    velocity = np.column_stack([t - 0.5, np.full_like(t, 1.0)])  # 1 rad/s^2 through 0
    kept = sliding(velocity, 1e-3, 0.01)
    slow = np.abs(t - 0.5) <= SLIDING_RAD_S
    out = np.flatnonzero(~kept[:, 0])
    assert out[0] == np.flatnonzero(slow)[0] - 10 and out[-1] == np.flatnonzero(slow)[-1] + 10
    assert np.all(kept[~np.isin(np.arange(t.size), out), 0])
    assert np.all(kept[:, 1])


def test_a_stuck_joint_s_rows_do_not_enter_the_fit() -> None:
    """Rows zeroed before the filter where a joint is slow: the regression of a log whose
    second joint's torque is garbage while it sits still is the same wherever that
    garbage is large or zero, away from its slow stretch (0 = 0 there exactly)."""
    model = _ur5()
    projection = base_projection(model)
    log = _short_log()
    q = log.position_rad.copy()
    q[400:600, 1] = q[400, 1]  # joint 2 at rest for 0.2 s
    effort = log.effort_nm.copy()
    quiet = ArmLog("a", log.joints, log.time_s, q, effort)
    effort_loud = effort.copy()
    effort_loud[420:580, 1] += 50.0  # whatever holds it
    loud = ArmLog("b", log.joints, log.time_s, q, effort_loud)
    a, b = stacked_regression(model, projection, quiet), stacked_regression(model, projection, loud)
    assert not np.all(a.used.reshape(a.samples, -1)[:, 1])  # the still stretch is out
    np.testing.assert_allclose(a.torque_nm, b.torque_nm, atol=1e-9)


@pytest.mark.slow
def test_identify_arm_reads_a_bag_end_to_end(tmp_path: Path, run: ArmRun, fit: ArmFit) -> None:
    bag = write_arm_bag(tmp_path / "arm_bag", run.log)
    out = tmp_path / "out"
    result = CliRunner().invoke(
        app, ["identify", "--arm", str(bag), "--robot", str(UR5_URDF), "--out", str(out)]
    )
    assert result.exit_code == 0, result.output
    assert "36 base parameters" in result.output
    report = json.loads((out / "arm_fit.json").read_text())
    fitted = [p["value"] for p in report["base_parameters"]]
    np.testing.assert_allclose(fitted, [v.value for v in fit.base_ls.values()], rtol=1e-6)
    # the URDF holds the bodies whose base parameters the report gives as consistent
    calibrated = model_from_urdf((out / "calibrated.urdf").read_bytes(), "calibrated")
    consistent = [p["consistent"] for p in report["base_parameters"]]
    base = fit.projection.matrix @ standard_parameters(calibrated)
    np.testing.assert_allclose(base, consistent, rtol=1e-9, atol=1e-12)
    # the scenario beside it: arm mode on that URDF, each joint's friction the fitted one
    scenario = load_scenario(out / "calibrated_arm.yaml")
    assert scenario.mode == "arm" and scenario.joints is None
    assert isinstance(scenario.robot, UrdfRobot)
    assert Path(scenario.robot.urdf) == (out / "calibrated.urdf").resolve()
    for j, joint in enumerate(fit.joints):
        coulomb, viscous, _ = joint_drive(scenario.robot, j, None, None, None)
        assert coulomb == pytest.approx(report["friction"][joint]["coulomb"]["value"], rel=1e-12)
        assert viscous == pytest.approx(report["friction"][joint]["viscous"]["value"], rel=1e-12)
        assert coulomb == pytest.approx(COULOMB_NM[j], rel=0.05)


@pytest.mark.slow
def test_excite_arm_writes_a_plan_inside_the_limits_and_warns(tmp_path: Path) -> None:
    """Ten SLSQP iterations already lower the condition number; the written plan (1 kHz)
    stays inside the URDF's position and velocity limits."""
    out = tmp_path / "plan.csv"
    args = ["excite", "--arm", "--robot", str(UR5_URDF), "--out", str(out)]
    result = CliRunner().invoke(app, [*args, "--duration-s", "10", "--iterations", "10"])
    assert result.exit_code == 0, result.output
    assert "self-collision and the workspace are NOT checked" in result.output
    table = np.loadtxt(out, delimiter=",", skiprows=1)
    model = _ur5()
    q, v = table[:, 1::2], table[:, 2::2]
    assert table.shape == (10_000, 13)
    assert np.all(q >= model.lowerPositionLimit) and np.all(q <= model.upperPositionLimit)
    assert np.all(np.abs(v) < model.velocityLimit)
    assert np.all(np.ptp(q, axis=0) > 0.05)  # every joint moves
    achieved, start = (float(x) for x in _numbers_after(result.output, "condition number"))
    assert achieved < 0.5 * start
    # it starts at rest at home and, one period later, is back there at rest: the
    # velocity and (from the differences of the CSV's 10 digits) the acceleration
    home = urdf_home(model)
    assert np.allclose(q[0], home, atol=1e-9) and np.allclose(v[0], 0.0, atol=1e-9)
    step_s = 1e-3
    start_accel, end_accel = (v[1] - v[0]) / step_s, (v[0] - v[-1]) / step_s
    peak_accel = np.abs(np.diff(v, axis=0)).max() / step_s
    assert np.abs(start_accel).max() < 0.01 * peak_accel
    assert np.abs(end_accel).max() < 0.01 * peak_accel
    assert np.allclose(q[-1] + v[-1] * step_s, home, atol=1e-6)


def test_at_rest_coefficients_cancel_the_start_s_velocity_and_acceleration() -> None:
    """Whatever the free harmonics, the series' q'(0) and q''(0) are zero (closed form)."""
    free = np.random.default_rng(3).normal(size=(4, 2, 4))
    motion = fourier_motion(at_rest_coefficients(free), np.zeros(4), 0.1, np.array([0.0, 2.5]))
    assert np.allclose(motion.velocity_rad_s[0], 0.0, atol=1e-12)
    assert np.allclose(motion.acceleration_rad_s2[0], 0.0, atol=1e-12)
    assert np.abs(motion.velocity_rad_s[1]).min() > 0.0  # and it still moves


@pytest.mark.slow
def test_excite_arm_writes_the_plan_as_a_joint_trajectory_bag(tmp_path: Path) -> None:
    """--format rosbag2: every joint of the URDF in one JointTrajectory, read back with
    rosbags' own reader, the CSV's positions and velocities at every sample after t = 0."""
    args = ["excite", "--arm", "--robot", str(UR5_URDF), "--duration-s", "10"]
    args += ["--iterations", "1"]
    runner = CliRunner()
    as_csv = runner.invoke(app, [*args, "--out", str(tmp_path / "plan.csv")])
    as_bag = runner.invoke(app, [*args, "--format", "rosbag2", "--out", str(tmp_path / "plan")])
    assert as_csv.exit_code == 0 and as_bag.exit_code == 0, as_csv.output + as_bag.output
    table = np.loadtxt(tmp_path / "plan.csv", delimiter=",", skiprows=1)
    with AnyReader([tmp_path / "plan"]) as reader:
        (connection,) = reader.connections
        assert (connection.topic, connection.msgtype) == (JOINT_TRAJECTORY_TOPIC, JOINT_TRAJECTORY)
        (message,) = [reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages()]
    assert list(message.joint_names) == list(_ur5().names[1:])
    points = message.points
    assert len(points) == table.shape[0] - 1
    starts_ns = [p.time_from_start.sec * 10**9 + p.time_from_start.nanosec for p in points]
    assert starts_ns == [k * 1_000_000 for k in range(1, table.shape[0])]
    positions = np.array([p.positions for p in points])
    velocities = np.array([p.velocities for p in points])
    np.testing.assert_allclose(positions, table[1:, 1::2], atol=1e-8)  # the CSV's digits
    np.testing.assert_allclose(velocities, table[1:, 2::2], atol=1e-8)


def test_excite_arm_refuses_a_plan_that_would_end_moving(tmp_path: Path) -> None:
    out = tmp_path / "plan.csv"
    args = ["excite", "--arm", "--robot", str(UR5_URDF), "--out", str(out)]
    result = CliRunner().invoke(app, [*args, "--duration-s", "15"])
    assert result.exit_code == 2, result.output
    assert "--duration-s: 15 s is not a whole number of the plan's 10 s periods" in result.output
    assert result.output.strip().count("\n") == 0 and not out.exists()


def _numbers_after(text: str, label: str) -> list[str]:
    line = text[text.index(label) :]
    return re.findall(r"[0-9.]+(?:e[+-]?[0-9]+)?", line)[:2]


def test_a_bag_without_one_of_the_urdf_s_joints_is_refused_in_one_line(tmp_path: Path) -> None:
    log = _short_log()
    renamed = ArmLog(
        log.source, (*log.joints[:-1], "gripper_joint"), log.time_s, log.position_rad, log.effort_nm
    )
    bag = write_arm_bag(tmp_path / "bag", renamed)
    result = CliRunner().invoke(app, ["identify", "--arm", str(bag), "--robot", str(UR5_URDF)])
    assert result.exit_code == 2
    assert "has no joint 'wrist_3_joint'" in result.output
    assert result.output.strip().count("\n") == 0
