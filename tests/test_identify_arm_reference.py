"""Whole-arm identification from a reference log, where no torque is logged
(`gaintune.ident.arm.output_error`, `gaintune identify --arm LOG --scenario`), against an
independent simulation of example-robot-data's UR5 under `pid` (`tests.arm_reference_sim`:
RK4 on pinocchio's `aba` at 16 kHz, the PID law written again, exact-sign friction
through the whole mass matrix, angle noise)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml
from typer.testing import CliRunner, Result

from gaintune.cli import app
from gaintune.ident.arm.output import calibrated_urdf
from gaintune.ident.arm.output_error import ArmReferenceFit, identify_arm_reference
from gaintune.ident.arm.reading import read_arm_reference_log
from gaintune.ident.arm.records import ArmLog, ArmReferenceLog, checked_reference_log
from gaintune.ident.arm.replay import ArmPlantValues, ArmReplay, arm_parameters
from gaintune.ident.log_records import LogError
from gaintune.sim.arm import SampleFriction, arm_plant_of, run_arm
from gaintune.sim.controllers import get_controller
from gaintune.sim.runner import arm_gains
from gaintune.sim.scenario import Scenario, load_scenario, scenario_from_mapping
from gaintune.sim.urdf import model_from_urdf
from tests.arm_reference_sim import (
    COULOMB_NM,
    INERTIA_SCALE,
    VISCOUS_NM_S,
    ReferenceRun,
    base_scenario,
    simulate_reference_run,
    write_reference_csv,
)
from tests.arm_sim import UR5_URDF
from tests.bags import write_arm_bag, write_arm_reference_bag

FIT = ["coulomb", "viscous", "inertia_scale"]
# recovered within this of the truth (measured on the 4 s log: 0.25 % at most)
TOLERANCE = 0.01
# the arm mode's own model error against RK4 (its 1 ms step with the rigid body's
# acceleration at the midpoint, its stick-slip): a bias of up to 0.25 % measured, which
# intervals from the sensor's noise do not hold; each is widened by this for the truth
MODEL_BIAS = 0.005


def _base() -> Scenario:
    return scenario_from_mapping(base_scenario())


def _log(run: ReferenceRun, base: Scenario) -> ArmReferenceLog:
    return checked_reference_log(
        "simulated", run.joints, run.time_s, run.position_rad, run.reference_rad, step_s=base.step_s
    )


def _truth(joints: tuple[str, ...]) -> dict[str, float]:
    return {
        **{f"coulomb.{j}": float(COULOMB_NM[i]) for i, j in enumerate(joints)},
        **{f"viscous.{j}": float(VISCOUS_NM_S[i]) for i, j in enumerate(joints)},
        "inertia_scale": INERTIA_SCALE,
    }


def _urdf_with_true_friction(folder: Path) -> Path:
    """The UR5's URDF with the simulated arm's friction in each joint's <dynamics>."""
    joints = model_from_urdf(UR5_URDF.read_bytes(), "ur5").names[1:]
    friction = {j: (float(COULOMB_NM[i]), float(VISCOUS_NM_S[i])) for i, j in enumerate(joints)}
    path = folder / "ur5_friction.urdf"
    path.write_bytes(calibrated_urdf(UR5_URDF.read_bytes(), None, "ur5", friction))
    return path


def _scenario_file(folder: Path, urdf: Path) -> Path:
    path = folder / "arm.yaml"
    path.write_text(yaml.safe_dump(base_scenario(urdf), sort_keys=False))
    return path


@pytest.fixture(scope="module")
def run() -> ReferenceRun:
    return simulate_reference_run(4.0)


@pytest.fixture(scope="module")
def fit(run: ReferenceRun) -> ArmReferenceFit:
    """Every joint's friction and the inertia scale, from the URDF's (no friction, scale 1)."""
    return identify_arm_reference(_base(), _log(run, _base()), ("pid", {}), FIT)


def test_plants_batched_by_friction_are_the_plants_run_one_by_one() -> None:
    """A run of samples each on its own friction (`ArmPlant.with_friction`) gives each
    sample what a run of its plant alone gives, to the bit."""
    base = _base().replace(duration_s=0.3, noise=None)
    spec = get_controller("pid")
    plants = [(np.full(6, 0.5), np.full(6, 2.0)), (COULOMB_NM, VISCOUS_NM_S)]
    friction = SampleFriction(np.stack([c for c, _ in plants]), np.stack([v for _, v in plants]))
    batched = arm_plant_of(base).with_friction(friction, 0.0)
    gains = arm_gains(base, spec, np.repeat(spec.gain_matrix({}), 2, axis=0), batched.joints)
    together = run_arm(batched, spec, gains, base, recorded=np.arange(2)).error_rad
    assert together is not None
    for i, (coulomb, viscous) in enumerate(plants):
        alone_plant = arm_plant_of(base).with_friction(
            SampleFriction(coulomb[None, :], viscous[None, :]), 0.0
        )
        alone = run_arm(alone_plant, spec, gains[:1], base, recorded=np.arange(1)).error_rad
        assert alone is not None
        np.testing.assert_array_equal(together[:, i], alone[:, 0])
    assert np.max(np.abs(together[:, 0] - together[:, 1])) > 1e-4  # the friction tells


def test_the_replay_of_the_true_plant_is_within_the_noise_of_the_independent_log(
    run: ReferenceRun,
) -> None:
    """Arm mode on the simulated arm's own plant replays its log to about the noise (2e-5
    rad): the two simulations agree, so the fit has something to recover."""
    base = _base()
    log = _log(run, base)
    replay = ArmReplay(base, log, ("pid", {}), arm_parameters(base, log.joints, FIT))
    (angles,) = replay.simulate_many([ArmPlantValues(COULOMB_NM, VISCOUS_NM_S, INERTIA_SCALE)])
    rms = np.sqrt(np.mean((angles - log.position_rad) ** 2, axis=0))
    assert np.all(rms < 3e-5), rms
    tracking = np.sqrt(np.mean((log.position_rad - log.reference_rad) ** 2, axis=0))
    assert np.all(tracking > 100 * rms)  # and the tracking error is far above it


@pytest.mark.slow
def test_every_joint_s_friction_and_the_inertia_scale_are_recovered(
    run: ReferenceRun, fit: ArmReferenceFit
) -> None:
    truth = _truth(run.joints)
    assert set(fit.fitted) == set(truth)
    errors = {k: fit.fitted[k].value / truth[k] - 1.0 for k in truth}
    assert max(abs(e) for e in errors.values()) < TOLERANCE, errors


@pytest.mark.slow
def test_the_fit_passes_every_joint_s_checks(fit: ArmReferenceFit) -> None:
    assert fit.forced == []
    for assessed in fit.assessments.values():
        assert all(c.passed for c in assessed.checks)
    record = fit.scenario.calibration
    assert record is not None and len(record.checks) == 3 * 6
    assert fit.scenario.inertia_scale == pytest.approx(INERTIA_SCALE, rel=TOLERANCE)


@pytest.mark.slow
def test_the_intervals_hold_the_truth_within_the_arm_mode_s_model_error(
    run: ReferenceRun, fit: ArmReferenceFit
) -> None:
    """Newey-West's intervals from the fit's Jacobian, each widened by MODEL_BIAS of its
    value, hold every true value; the intervals are no wider than a few percent."""
    for name, true in _truth(run.joints).items():
        v = fit.fitted[name]
        slack = MODEL_BIAS * v.value
        assert v.ci95_low - slack <= true <= v.ci95_high + slack, (name, v, true)
        assert v.ci95_high - v.ci95_low < 0.05 * v.value, (name, v)


def test_a_reference_csv_reads_back_and_a_missing_column_is_refused_in_one_line(
    tmp_path: Path,
) -> None:
    run = simulate_reference_run(0.6)
    path = write_reference_csv(tmp_path / "arm.csv", run)
    back = read_arm_reference_log(path, run.joints, 1e-3)
    np.testing.assert_array_equal(back.position_rad, run.position_rad)
    np.testing.assert_array_equal(back.reference_rad, run.reference_rad)
    lines = path.read_text().splitlines()
    header = lines[0].split(",")
    keep = [i for i, name in enumerate(header) if name != "elbow_joint.r"]
    broken = tmp_path / "broken.csv"
    broken.write_text("\n".join(",".join(line.split(",")[i] for i in keep) for line in lines))
    with pytest.raises(LogError, match="no column 'elbow_joint.r'"):
        read_arm_reference_log(broken, run.joints, 1e-3)
    scenario = _scenario_file(tmp_path, UR5_URDF)
    result = CliRunner().invoke(
        app, ["identify", "--arm", str(broken), "--scenario", str(scenario)]
    )
    assert result.exit_code == 2
    assert "no column 'elbow_joint.r'" in result.output
    assert result.output.strip().count("\n") == 0  # one line
    # a reference log given to the torque path says where it goes
    result = CliRunner().invoke(app, ["identify", "--arm", str(path), "--robot", str(UR5_URDF)])
    assert result.exit_code == 2 and "--scenario ARM_SCENARIO" in result.output


def test_a_bag_of_the_controller_state_reads_as_its_csv(tmp_path: Path) -> None:
    """The JTC's state of every joint (by name, in another order) gives the CSV's log;
    a bag without that topic is refused in one line naming the bag's topics."""
    run = simulate_reference_run(0.6)
    bag = write_arm_reference_bag(
        tmp_path / "run", run.joints, run.time_s, run.position_rad, run.reference_rad
    )
    back = read_arm_reference_log(bag, run.joints, 1e-3)
    np.testing.assert_array_equal(back.position_rad, run.position_rad)
    np.testing.assert_array_equal(back.reference_rad, run.reference_rad)
    effort = np.zeros_like(run.position_rad)
    states = write_arm_bag(
        tmp_path / "states", ArmLog("states", run.joints, run.time_s, run.position_rad, effort)
    )
    scenario = _scenario_file(tmp_path, UR5_URDF)
    result = CliRunner().invoke(
        app, ["identify", "--arm", str(states), "--scenario", str(scenario)]
    )
    assert result.exit_code == 2, result.output
    assert "/joint_trajectory_controller/controller_state" in result.output
    assert result.output.strip().count("\n") == 0  # one line


def _identify_inertia_scale(folder: Path, run: ReferenceRun, out: Path) -> Result:
    """`identify --arm LOG --scenario` of the run's CSV, the inertia scale alone fitted on
    a URDF that holds the true friction (the fast case: one parameter)."""
    log = write_reference_csv(folder / "arm.csv", run)
    scenario = _scenario_file(folder, _urdf_with_true_friction(folder))
    args = ["identify", "--arm", str(log), "--scenario", str(scenario), "--fit", "inertia_scale"]
    return CliRunner().invoke(app, [*args, "--out", str(out)])


def test_identify_arm_scenario_writes_the_calibrated_arm(tmp_path: Path) -> None:
    """With the true friction in the URDF, the inertia scale alone: the CLI fits it,
    accepts it, and writes a calibrated URDF, an arm scenario on it and the report."""
    run = simulate_reference_run(3.0)
    out = tmp_path / "calibrated"
    result = _identify_inertia_scale(tmp_path, run, out)
    assert result.exit_code == 0, result.output
    assert "inertia_scale" in result.output and "wrist_3_joint" in result.output
    calibrated = load_scenario(out / "calibrated_arm.yaml")
    assert calibrated.mode == "arm"
    assert calibrated.inertia_scale == pytest.approx(INERTIA_SCALE, rel=0.005)
    assert calibrated.calibration is not None and calibrated.calibration.forced == []
    model = model_from_urdf((out / "calibrated.urdf").read_bytes(), "calibrated")
    np.testing.assert_allclose(model.friction, COULOMB_NM)
    np.testing.assert_allclose(model.damping, VISCOUS_NM_S)
    original = model_from_urdf(UR5_URDF.read_bytes(), "ur5")
    for j in range(1, model.njoints):  # the inertials kept
        np.testing.assert_allclose(
            model.inertias[j].toDynamicParameters(),
            original.inertias[j].toDynamicParameters(),
            atol=1e-12,
        )
    report = json.loads((out / "arm_fit.json").read_text())
    assert report["matched"] == "angle" and set(report["checks"]) == set(run.joints)
    # the calibrated scenario simulates each joint with its fitted friction
    plant = arm_plant_of(calibrated)
    np.testing.assert_allclose(plant.inputs.coulomb_nm, COULOMB_NM)


def test_a_log_of_other_gains_is_refused_by_the_gate(tmp_path: Path) -> None:
    """The robot ran kp 0.7 times the gains the fit is told: refused, one line per failed
    check, nothing written."""
    run = simulate_reference_run(2.0, kp_scale=0.7)
    out = tmp_path / "calibrated"
    result = _identify_inertia_scale(tmp_path, run, out)
    assert result.exit_code == 2, result.output
    assert "fit refused" in result.output and "whiteness" in result.output
    assert not out.exists()
