"""`gaintune excite --format rosbag2`: the plan as one JointTrajectory for the joint
trajectory controller, read back by rosbags' own AnyReader (not gaintune's reader)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import yaml
from rosbags.highlevel import AnyReader
from typer.testing import CliRunner

from gaintune.cli import app
from gaintune.ident.rosbag_plan import JOINT_TRAJECTORY, JOINT_TRAJECTORY_TOPIC
from tests.test_identify import ELBOW, ROBOT_SET

PLAN = ["--kind", "multisine", "--amplitude-rad", "0.2", "--band-hz", "0.5", "3"]
PLAN += ["--duration-s", "4", *ROBOT_SET]


def _excite(*args: str) -> str:
    result = CliRunner().invoke(app, ["excite", ELBOW, *PLAN, *args])
    assert result.exit_code == 0, result.output
    return result.output


def test_a_plan_as_a_bag_holds_the_csv_s_samples_for_every_joint(tmp_path: Path) -> None:
    _excite("--out", str(tmp_path / "plan.csv"))
    _excite("--format", "rosbag2", "--out", str(tmp_path / "plan"))
    csv = np.loadtxt(tmp_path / "plan.csv", delimiter=",", skiprows=1)
    metadata = yaml.safe_load((tmp_path / "plan" / "metadata.yaml").read_text())
    assert metadata["rosbag2_bagfile_information"]["version"] == 8
    with AnyReader([tmp_path / "plan"]) as reader:
        (connection,) = reader.connections
        assert (connection.topic, connection.msgtype) == (JOINT_TRAJECTORY_TOPIC, JOINT_TRAJECTORY)
        (message,) = [reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages()]
    assert list(message.joint_names) == ["shoulder", "elbow"]  # the example URDF's joints
    assert (message.header.stamp.sec, message.header.stamp.nanosec) == (0, 0)  # start now
    points = message.points
    assert len(points) == csv.shape[0] - 1  # t = 0 is home, where the joint starts
    positions = np.array([p.positions for p in points])
    velocities = np.array([p.velocities for p in points])
    starts_ns = [p.time_from_start.sec * 10**9 + p.time_from_start.nanosec for p in points]
    assert starts_ns == [k * 1_000_000 for k in range(1, csv.shape[0])]
    assert np.allclose(positions[:, 1], csv[1:, 1], atol=1e-8)  # the CSV's 9 digits
    assert np.all(positions[:, 0] == positions[0, 0]) and np.all(velocities[:, 0] == 0.0)
    # the velocity is the plan's own: its mean over each period is the position's step,
    # within 0.2 % of the peak speed (the most where the fade in and out ends)
    mean_velocity = (velocities[1:, 1] + velocities[:-1, 1]) / 2
    error = np.abs(mean_velocity - np.diff(positions[:, 1]) / 1e-3)
    assert error.max() < 2e-3 * np.abs(velocities[:, 1]).max()


def test_an_existing_bag_is_not_overwritten(tmp_path: Path) -> None:
    _excite("--format", "rosbag2", "--out", str(tmp_path / "plan"))
    before = (tmp_path / "plan" / "metadata.yaml").read_text()
    result = CliRunner().invoke(
        app, ["excite", ELBOW, *PLAN, "--format", "rosbag2", "--out", str(tmp_path / "plan")]
    )
    assert result.exit_code == 2 and "exists already" in result.output, result.output
    assert (tmp_path / "plan" / "metadata.yaml").read_text() == before
    unknown = CliRunner().invoke(app, ["excite", ELBOW, "--format", "bag", "--out", "x"])
    assert unknown.exit_code == 2 and "--format: 'bag' is not csv or rosbag2" in unknown.output
