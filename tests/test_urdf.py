"""A user's URDF as a scenario's robot: its dynamics against hand-computed D(q) and G(q),
its limits as the defaults, and hostile or broken files refused with a message."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import yaml
from typer.testing import CliRunner

from gaintune.cli import app
from gaintune.sim import robot
from gaintune.sim.plant import joint_plant_of
from gaintune.sim.runner import simulate
from gaintune.sim.scenario import UrdfRobot, load_scenario, scenario_from_mapping
from gaintune.sim.urdf import MAX_URDF_BYTES, UrdfError, check_urdf, sha256_of
from tests.robots.two_link import TwoLink

ARM = TwoLink()
ANGLES = [(0.0, 0.0), (0.3, -0.7), (-1.2, 2.0), (2.5, 1.1)]


@pytest.fixture
def urdf(tmp_path: Path) -> Path:
    return ARM.write(tmp_path)


def test_the_model_of_a_urdf_has_the_hand_computed_mass_matrix_and_gravity(urdf: Path) -> None:
    model, home = robot.load_model(UrdfRobot(urdf=str(urdf)))
    data = model.createData()
    assert list(model.names)[1:] == ["shoulder", "elbow"]
    np.testing.assert_array_equal(home, [0.0, 0.0])  # zero is inside both joints' limits
    for q1, q2 in ANGLES:
        q = np.array([q1, q2])
        np.testing.assert_allclose(pin.crba(model, data, q), ARM.mass_matrix(q1, q2), rtol=1e-12)
        np.testing.assert_allclose(
            pin.computeGeneralizedGravity(model, data, q), ARM.gravity(q1, q2), rtol=1e-12
        )


def test_joint_mode_holds_the_shoulder_and_tabulates_the_elbow_s_gravity(urdf: Path) -> None:
    """D_22 is constant; G_2(q2) at the shoulder's home angle, as the kernel interpolates."""
    shoulder = 0.4
    sc = scenario_from_mapping(
        {"robot": {"urdf": str(urdf)}, "joint": "elbow", "home": [shoulder, 0.0], "payload": None}
    )
    plant = joint_plant_of(sc)
    assert plant.inertia_kgm2[0] == pytest.approx(ARM.mass_matrix(shoulder, 0.0)[1][1], rel=1e-12)
    dynamics = robot.cached_joint_dynamics(sc.robot, "elbow", (shoulder, 0.0), 0.0, "")
    for q2 in (-2.0, -0.5, 0.0, 1.3):
        expected = ARM.gravity(shoulder, q2)[1]
        # a 4096-point table over one turn: linear interpolation within 1e-5 Nm here
        assert dynamics.gravity(q2) == pytest.approx(expected, abs=1e-5)


def test_the_urdf_s_limits_and_friction_are_the_scenario_s_defaults(urdf: Path) -> None:
    spec = UrdfRobot(urdf=str(urdf))
    assert robot.default_torque_limit(spec, 0) == ARM.effort_nm[0]
    assert robot.default_torque_limit(spec, 1) == ARM.effort_nm[1]
    assert robot.default_friction(spec, 0) == (ARM.shoulder_friction_nm, ARM.shoulder_damping_nm_s)
    assert robot.default_friction(spec, 1) == (0.0, 0.0)
    limits = robot.joint_limits(spec, "elbow", None)
    assert (limits.lower_rad, limits.upper_rad) == (ARM.lower_rad[1], ARM.upper_rad[1])
    assert (limits.velocity_rad_s, limits.torque_nm) == (ARM.velocity_rad_s[1], ARM.effort_nm[1])
    sc = scenario_from_mapping({"robot": {"urdf": str(urdf)}, "joint": "shoulder"})
    plant = joint_plant_of(sc)
    assert plant.inputs.tau_max_nm[0] == ARM.effort_nm[0]
    assert plant.inputs.coulomb_nm[0] == ARM.shoulder_friction_nm
    assert plant.inputs.viscous_nm_s[0] == ARM.shoulder_damping_nm_s


@pytest.mark.parametrize("inertia_scale", [1.0, 1.5])
def test_arm_mode_with_one_moving_joint_reproduces_joint_mode_on_a_urdf(
    urdf: Path, inertia_scale: float
) -> None:
    """Also with the plant's inertia error: D_jj scaled in joint mode, armature in arm mode."""
    base = {
        "inertia_scale": inertia_scale,
        "robot": {"urdf": str(urdf)},
        "joint": "elbow",
        "home": [0.4, 0.0],
        "duration_s": 1.0,
        "payload": {"mass_kg": 0.5, "t_s": 0.5, "frame": "tool0"},
        "reference": {"kind": "step", "amplitude_rad": 0.3, "start_s": 0.1},
    }
    gains = {"kp": 300.0, "ki": 100.0, "kd": 20.0}
    joint = simulate(scenario_from_mapping(base), "pid", gains, record=True)
    arm = simulate(
        scenario_from_mapping({**base, "mode": "arm", "joints": ["elbow"]}),
        "pid",
        gains,
        record=True,
    )
    assert joint.success[0]
    np.testing.assert_allclose(arm.position_rad[0], joint.position_rad[0], atol=1e-6)


def test_a_scenario_file_s_urdf_path_is_relative_to_the_file(tmp_path: Path) -> None:
    (tmp_path / "robots").mkdir()
    ARM.write(tmp_path / "robots")
    path = tmp_path / "sc.yaml"
    path.write_text(yaml.safe_dump({"robot": {"urdf": "robots/two_link.urdf"}, "joint": "elbow"}))
    sc = load_scenario(path)
    assert isinstance(sc.robot, UrdfRobot)
    assert Path(sc.robot.urdf) == (tmp_path / "robots" / "two_link.urdf").resolve()
    assert robot.joint_name(sc.robot, sc.joint) == "elbow"


def test_a_pinned_sha256_refuses_a_file_that_changed(urdf: Path) -> None:
    pinned = UrdfRobot(urdf=str(urdf), sha256=sha256_of(urdf.read_bytes()))
    robot.load_model(pinned)
    urdf.write_text(ARM.urdf().replace('value="1.0"', 'value="1.5"'))
    with pytest.raises(UrdfError, match="changed"):
        robot.load_model(pinned)


BILLION_LAUGHS = """<?xml version="1.0"?>
<!DOCTYPE lolz [<!ENTITY lol "lol"><!ENTITY lol1 "&lol;&lol;&lol;&lol;&lol;&lol;&lol;&lol;">
<!ENTITY lol2 "&lol1;&lol1;&lol1;&lol1;&lol1;&lol1;&lol1;&lol1;&lol1;&lol1;">
<!ENTITY lol3 "&lol2;&lol2;&lol2;&lol2;&lol2;&lol2;&lol2;&lol2;&lol2;&lol2;">]>
<robot name="&lol3;"><link name="base"/></robot>"""
EXTERNAL_ENTITY = """<?xml version="1.0"?>
<!DOCTYPE robot [<!ENTITY secret SYSTEM "file:///etc/passwd">]>
<robot name="x"><link name="&secret;"/></robot>"""

HOSTILE = {
    "entity expansion": (BILLION_LAUGHS, "DTD or entities"),
    "external entity": (EXTERNAL_ENTITY, "DTD or entities"),
    "missing link": (
        ARM.urdf().replace('<child link="fore"/>', '<child link="nowhere"/>'),
        "joint 'elbow': its child link 'nowhere' is not declared",
    ),
    "negative mass": (ARM.urdf(mass_override="-2.0"), "link 'upper': negative mass -2 kg"),
    "not a number": (ARM.urdf(mass_override="heavy"), "link 'upper': mass: value='heavy'"),
    "indefinite inertia": (
        ARM.urdf().replace('iyy="0.02" izz="0.03" ixy="0"', 'iyy="0.02" izz="0.03" ixy="0.5"'),
        "link 'upper': the inertia matrix is not positive semi-definite",
    ),
    "not xml": ("<robot name='x'><link name='a'>", "not well-formed XML"),
    "not a robot": ("<sdf version='1.6'/>", "the root element is <sdf>"),
    "no moving joint": ('<robot name="r"><link name="a"/></robot>', "no moving single-axis"),
    "two parents": (
        ARM.urdf().replace(
            "</robot>",
            '<joint name="again" type="fixed"><parent link="base"/><child link="fore"/></joint>'
            "</robot>",
        ),
        "link 'fore' has a second parent",
    ),
}


@pytest.mark.parametrize("case", list(HOSTILE))
def test_a_hostile_or_broken_urdf_is_refused_with_what_is_wrong(case: str) -> None:
    text, message = HOSTILE[case]
    with pytest.raises(UrdfError, match="urdf: .*" + _literal(message)):
        check_urdf(text.encode(), "urdf")


def test_a_50_mb_urdf_is_refused_before_it_is_parsed(tmp_path: Path) -> None:
    big = ARM.urdf().replace("</robot>", "<!--" + "x" * (50 * 1024 * 1024) + "--></robot>")
    with pytest.raises(UrdfError, match="above the 4 MiB limit"):
        check_urdf(big.encode(), "urdf")
    path = tmp_path / "big.urdf"
    path.write_text(big)
    assert path.stat().st_size > MAX_URDF_BYTES
    with pytest.raises(UrdfError, match="above the URDF size limit"):
        robot.load_model(UrdfRobot(urdf=str(path)))


@pytest.mark.parametrize("case", ["entity expansion", "negative mass", "missing link"])
def test_the_command_line_exits_2_with_one_line_on_a_bad_urdf(tmp_path: Path, case: str) -> None:
    (tmp_path / "bad.urdf").write_text(HOSTILE[case][0])
    scenario = tmp_path / "sc.yaml"
    scenario.write_text(yaml.safe_dump({"robot": {"urdf": "bad.urdf"}, "joint": "elbow"}))
    result = CliRunner().invoke(
        app, ["simulate", "--scenario", str(scenario), "--controller", "pid"]
    )
    assert result.exit_code == 2, result.output
    lines = [line for line in result.output.splitlines() if line.strip()]
    assert len(lines) == 1 and "bad.urdf" in lines[0], result.output
    assert "Traceback" not in result.output


def test_a_missing_urdf_file_names_the_path(tmp_path: Path) -> None:
    with pytest.raises(UrdfError, match="cannot read .*nothing.urdf"):
        robot.load_model(UrdfRobot(urdf=str(tmp_path / "nothing.urdf")))


def _literal(text: str) -> str:
    import re

    return re.escape(text)


def test_a_tuned_pid_on_the_urdf_arm_tracks_a_step(urdf: Path) -> None:
    """End to end on the user's robot: the default gains are not for this arm, tuned
    ones settle the elbow within a degree."""
    from gaintune.tuner.study import study_from_mapping

    study = study_from_mapping(
        {
            "robot": {"urdf": str(urdf)},
            "joint": "elbow",
            "scenarios": [
                {
                    "name": "step",
                    "duration_s": 1.0,
                    "payload": None,
                    "noise": None,
                    "reference": {"kind": "step", "amplitude_rad": 0.5, "start_s": 0.05},
                }
            ],
            "controllers": ["pid"],
            "optimizer": {"name": "pso", "particles": 12, "iterations": 8},
            "robustness": False,
            "seed": 3,
        },
        "test",
        urdf.parent,
    )
    from gaintune.tuner.tuning import run_tuning

    result = run_tuning(study.tune_spec("pid"))
    metrics = result.scenario_metrics["step"]
    assert metrics["success"]
    assert metrics["steady_state_error_deg"] < 1.0
    assert math.isfinite(result.best_objective)
