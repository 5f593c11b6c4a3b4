"""Issue 25's round trip on a whole arm, through the command line as a user runs it.

A rosbag2 recording, written by rosbags' own writer, of an independent simulation of
example-robot-data's UR5 (`tests.arm_sim`: perturbed inertials, exact Coulomb friction,
sensor noise) goes through `identify --arm` (calibrated.urdf and the arm-mode scenario
calibrated_arm.yaml on it), `tune` (a study on that scenario: every joint following a
trajectory as a joint_trajectory_controller interpolates it, `ros2_pid` with i fixed at
0, the JTC's default PD) and `export --format ros2_control` for each ROS 2 distribution
the export supports; each file written is read back and checked name by name and type
by type against that distribution's JTC parameter definition
(`tests.test_ros2_control.check_jtc_document`). The tuning budget is tiny: this is about
the chain and the file, not the gains' quality.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

from gaintune.cli import app
from gaintune.tuner.ros2_control import ROS_DISTROS
from tests.arm_sim import UR5_URDF, simulate_arm
from tests.bags import write_arm_bag
from tests.test_ros2_control import JTC, check_jtc_document

GOAL_TOLERANCE_RAD = 0.002
# the study a user writes beside the identified folder: the calibrated scenario at the
# log's own home, 0.1 rad on every joint in 0.3 s (a cubic spline, at rest at both
# ends), held to 0.6 s; 4 particles x 2 iterations
STUDY = f"""
name: arm-round-trip
scenarios:
  - file: identified/calibrated_arm.yaml
    set:
      home: [0.0, -1.2, 1.3, -1.5, -1.5, 0.0]
      duration_s: 0.6
      reference:
        kind: trajectory
        waypoints:
          - {{time_s: 0.0, position_rad: 0.0, velocity_rad_s: 0.0}}
          - {{time_s: 0.3, position_rad: 0.1, velocity_rad_s: 0.0}}
        goal_tolerance_rad: {GOAL_TOLERANCE_RAD}
controllers: [ros2_pid]
optimizer: {{name: pso, particles: 4, iterations: 2}}
robustness: false
seed: 1
search_space:
  ros2_pid:
    i: {{fixed: 0.0}}
"""


@pytest.mark.slow
def test_a_simulated_arm_s_bag_goes_through_identify_tune_and_export(tmp_path: Path) -> None:
    run = simulate_arm(duration_s=10.0, seed=7)  # 10 s: 36 base parameters, as 20 s gives
    joints = list(run.nominal.names[1:])
    bag = write_arm_bag(tmp_path / "arm_bag", run.log)
    cli = CliRunner()

    identified = tmp_path / "identified"
    identify = ["identify", "--arm", str(bag), "--robot", str(UR5_URDF), "--out", str(identified)]
    result = cli.invoke(app, identify)
    assert result.exit_code == 0, result.output
    assert "36 base parameters" in result.output

    study, best = tmp_path / "study.yaml", tmp_path / "best.yaml"
    study.write_text(STUDY)
    result = cli.invoke(app, ["tune", str(study), "--controller", "ros2_pid", "--out", str(best)])
    assert result.exit_code == 0, result.output
    tuned = yaml.safe_load(best.read_text())
    # tuned on the identified arm, every joint its block (one shared set: the default)
    assert tuned["controller"] == "ros2_pid"
    assert Path(tuned["robot"]["urdf"]) == (identified / "calibrated.urdf").resolve()
    assert tuned["joints"] == joints and list(tuned["gains"]) == joints
    assert tuned["gains"][joints[0]]["i"] == 0.0

    assert set(ROS_DISTROS) == set(JTC)  # a definition to check each distro against
    limits = dict(zip(joints, run.nominal.effortLimit, strict=True))  # the URDF's
    for distro in ROS_DISTROS:
        exported = tmp_path / f"jtc_{distro}.yaml"
        export = ["export", str(best), "--format", "ros2_control", "--ros-distro", distro]
        result = cli.invoke(app, [*export, "--out", str(exported)])
        if distro == "humble":  # its PID has no output clamp: ros2_pid's law cannot run
            assert result.exit_code == 2
            assert result.output.startswith("error: --ros-distro humble:")
            assert result.output.strip().count("\n") == 0
            assert not exported.exists()
            continue
        assert result.exit_code == 0, result.output
        parameters = check_jtc_document(yaml.safe_load(exported.read_text()), distro)
        assert parameters["joints"] == joints
        for joint in joints:
            written, given = parameters["gains"][joint], tuned["gains"][joint]
            assert (written["p"], written["i"], written["d"]) == (given["p"], 0.0, given["d"])
            limit = float(limits[joint])
            assert (written["u_clamp_min"], written["u_clamp_max"]) == (-limit, limit)
            assert -limit <= written["i_clamp_min"] and written["i_clamp_max"] <= limit
            assert parameters["constraints"][joint]["goal"] == GOAL_TOLERANCE_RAD
        assert np.isfinite([g["p"] for g in parameters["gains"].values()]).all()
