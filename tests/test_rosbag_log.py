"""rosbag2 recordings as logs (`gaintune.ident.rosbag_log`): bags written by rosbags' own
writer (sqlite3 and MCAP) from the project's synthetic logs give the fit the equivalent
CSV gives, to the last digit; jitter, dropped messages, unsorted stamps and another rate
are resampled within the stated tolerance and refused beyond it; a missing topic or
joint is one line naming it and what the bag has (exit code 2)."""

from __future__ import annotations

import json
import re
import sqlite3
from pathlib import Path

import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

from gaintune.cli import app
from gaintune.ident.excitation import make_plan
from gaintune.ident.log import BagTopics, LogError, RobotLog, TorqueLog, read_log
from gaintune.ident.ros_types import CONTROLLER_STATE, DISTROS, JOINT_STATE, distro_typestore
from gaintune.ident.rosbag_log import (
    CONTROLLER_STATE_TOPIC,
    MAX_GAP_PERIODS,
    read_bag_recording,
)
from gaintune.ident.synthetic import synthetic_log, write_log
from gaintune.sim.scenario import Scenario, scenario_from_mapping
from tests.bags import FIRST_STAMP_NS, STORAGES, Recording, write_bag
from tests.robots.two_link import TwoLink
from tests.test_identify import (
    ELBOW,
    ROBOT_GAINS,
    ROBOT_SET,
    TORQUE_FIT,
    torque_log_csv,
)

STEP_S = 0.001
ELBOW_TOPICS = BagTopics(joint="elbow")


@pytest.fixture(scope="module")
def base(tmp_path_factory: pytest.TempPathFactory) -> Scenario:
    """test_identify's two-link elbow, without friction feed-forward or payload."""
    urdf = TwoLink().write(tmp_path_factory.mktemp("robot"))
    return scenario_from_mapping(
        {
            "robot": {"urdf": str(urdf)},
            "joint": "elbow",
            "home": [0.4, 0.0],
            "friction": {"feedforward_fraction": 0.0},
            "payload": None,
            "external_disturbance": None,
        }
    )


def _sine_log(stamp_ns: np.ndarray) -> RobotLog:
    """A 2 Hz sine reference and a lagging angle, sampled at `stamp_ns` exactly."""
    t = (stamp_ns - FIRST_STAMP_NS) / 1e9
    return RobotLog("sine", t, 0.1 * np.sin(4 * np.pi * (t - 0.01)), 0.1 * np.sin(4 * np.pi * t))


def _grid_ns(samples: int) -> np.ndarray:
    return FIRST_STAMP_NS + np.arange(samples, dtype=np.int64) * 1_000_000


# the linear interpolation's bound, max |f''| h^2 / 8, for the 0.1 rad 2 Hz sine over h
def _interpolation_bound(gap_s: float) -> float:
    return 0.1 * (4 * np.pi) ** 2 * gap_s**2 / 8


def test_every_distro_s_types_have_the_fields_the_reader_uses() -> None:
    """rosbags' store of each distro (sensor_msgs) and the controller state registered
    from control_msgs' .msg text: the fields `rosbag_log` reads, in the released order."""
    for distro in DISTROS:
        store = distro_typestore(distro)
        joint_state = list(store.fielddefs[JOINT_STATE][1])
        assert [f[0] for f in joint_state] == ["header", "name", "position", "velocity", "effort"]
        state = [f[0] for f in store.fielddefs[CONTROLLER_STATE][1]]
        assert state[:6] == ["header", "joint_names", "reference", "feedback", "error", "output"]
        assert ("desired" in state) == (distro == "humble")
        assert ("speed_scaling_factor" in state) == (distro != "humble")


def _write_scenario(scenario: Scenario, path: Path) -> Path:
    path.write_text(yaml.safe_dump(scenario.model_dump(mode="json")))
    return path


@pytest.mark.parametrize("storage", list(STORAGES))
def test_a_bag_gives_the_fit_of_the_equivalent_csv(
    tmp_path: Path, base: Scenario, storage: str
) -> None:
    """A reference log of a heavier elbow, as CSV and as the controller's state in a
    bag: the same samples, and `gaintune identify` prints the same fit and writes the
    same calibrated scenario but for the log's path."""
    truth = base.replace(inertia_scale=1.3)
    plan = make_plan(
        base,
        "multisine",
        amplitude_rad=0.2,
        band_hz=(1.0, 3.0),
        duration_s=2.0,
        controller="pid",
        gains=ROBOT_GAINS,
    )
    csv = tmp_path / "log.csv"
    write_log(synthetic_log(truth, plan.reference_rad, "pid", ROBOT_GAINS), csv)
    from_csv = read_log(csv, base.step_s)
    assert isinstance(from_csv, RobotLog)
    bag = write_bag(tmp_path / "bag", from_csv, Recording(storage=storage))
    from_bag = read_log(bag, base.step_s, ELBOW_TOPICS)
    assert isinstance(from_bag, RobotLog)
    assert np.array_equal(from_bag.position_rad, from_csv.position_rad)
    assert np.array_equal(from_bag.reference_rad, from_csv.reference_rad)
    scenario = _write_scenario(base, tmp_path / "base.yaml")
    printed, written = [], []
    for log in (csv, bag):
        out = tmp_path / f"calibrated_{log.name}.yaml"
        args = ["identify", str(log), "--scenario", str(scenario), "--fit", "inertia_scale"]
        result = CliRunner().invoke(app, [*args, *ROBOT_SET, "--out", str(out)])
        assert result.exit_code == 0, result.output
        shown = result.output.replace(str(log), "LOG").replace(str(out), "OUT")
        printed.append(re.sub(r"in [0-9.]+ s", "", shown))
        calibrated = yaml.safe_load(out.read_text())
        assert calibrated["calibration"].pop("log") == str(log)  # written absolute
        written.append(calibrated)
    assert "inertia_scale" in printed[0] and printed[1] == printed[0]
    assert written[1] == written[0]


def _torque_files(tmp_path: Path, base: Scenario, storage: str) -> tuple[Path, Path, Path]:
    """(a torque log as CSV, the same as a bag, the base scenario of the ideal actuator)."""
    ideal, csv = torque_log_csv(tmp_path, base)
    from_csv = read_log(csv, ideal.step_s)
    bag = write_bag(tmp_path / f"tau_{storage}", from_csv, Recording(storage=storage))
    return csv, bag, _write_scenario(ideal, tmp_path / "base.yaml")


@pytest.mark.parametrize("storage", list(STORAGES))
def test_identify_reads_a_torque_log_from_the_joint_states(
    tmp_path: Path, base: Scenario, storage: str
) -> None:
    """Through the command line: the bag folder and its storage file print the numbers
    the CSV prints."""
    csv, bag, scenario = _torque_files(tmp_path, base, storage)
    storage_file = next(p for p in bag.iterdir() if p.suffix in (".db3", ".mcap"))
    outputs = []
    for log in (csv, bag, storage_file):
        args = ["identify", str(log), "--scenario", str(scenario), "--fit", ",".join(TORQUE_FIT)]
        result = CliRunner().invoke(app, args)
        assert result.exit_code == 0, result.output
        assert "inverse dynamics" in result.output
        outputs.append(result.output.replace(str(log), "LOG"))
    assert outputs[1] == outputs[0] and outputs[2] == outputs[0]


def test_jitter_and_a_dropped_message_are_resampled_within_the_bound(tmp_path: Path) -> None:
    """Stamps off the period by up to a quarter period and one message lost: every
    sample lands on the period from the first stamp, within linear interpolation's
    error bound of the signal itself (at stamps on the period: exactly)."""
    grid = _grid_ns(1000)
    jitter = np.random.default_rng(0).uniform(-250_000, 250_000, grid.size).astype(np.int64)
    jitter[0] = jitter[-1] = 0
    stamps = np.delete(grid + jitter, 400)
    log = read_log(
        write_bag(tmp_path / "bag", _sine_log(stamps), Recording(stamp_ns=stamps)),
        STEP_S,
        ELBOW_TOPICS,
    )
    assert isinstance(log, RobotLog)
    assert np.array_equal(log.time_s, np.arange(1000) * STEP_S)
    exact = _sine_log(grid)
    widest_gap_s = np.diff(stamps).max() / 1e9
    assert widest_gap_s <= MAX_GAP_PERIODS * STEP_S
    error = np.abs(log.reference_rad - exact.reference_rad)
    assert error.max() <= _interpolation_bound(widest_gap_s)
    assert error.max() > 1e-9  # the jitter was there, and was interpolated
    assert log.position_rad[0] == exact.position_rad[0]


def test_unsorted_stamps_are_put_in_order(tmp_path: Path) -> None:
    """A recorder that stored the messages out of order: read by header stamp, the same
    log as the one stored in order."""
    stamps = _grid_ns(1000)
    shuffled = np.random.default_rng(1).permutation(stamps.size)
    log = _sine_log(stamps)
    in_order = read_log(write_bag(tmp_path / "a", log), STEP_S, ELBOW_TOPICS)
    stored = Recording(storage="mcap", stored_order=shuffled)
    out_of_order = read_log(write_bag(tmp_path / "b", log, stored), STEP_S, ELBOW_TOPICS)
    assert isinstance(in_order, RobotLog) and isinstance(out_of_order, RobotLog)
    assert np.array_equal(in_order.reference_rad, log.reference_rad)
    assert np.array_equal(out_of_order.reference_rad, in_order.reference_rad)
    assert np.array_equal(out_of_order.position_rad, in_order.position_rad)


def test_a_recording_at_half_the_control_rate_is_resampled(tmp_path: Path) -> None:
    stamps = FIRST_STAMP_NS + np.arange(500, dtype=np.int64) * 2_000_000  # 500 Hz
    log = read_log(write_bag(tmp_path / "bag", _sine_log(stamps)), STEP_S, ELBOW_TOPICS)
    assert log.samples == 999
    error = np.abs(log.reference_rad - _sine_log(_grid_ns(999)).reference_rad)
    assert error.max() <= _interpolation_bound(2 * STEP_S)


def test_a_recording_at_twice_the_control_rate_keeps_the_samples_on_the_period(
    tmp_path: Path,
) -> None:
    stamps = FIRST_STAMP_NS + np.arange(2000, dtype=np.int64) * 500_000  # 2 kHz
    recorded = _sine_log(stamps)
    log = read_log(write_bag(tmp_path / "bag", recorded), STEP_S, ELBOW_TOPICS)
    assert log.samples == 1000
    assert isinstance(log, RobotLog)
    assert np.array_equal(log.reference_rad, recorded.reference_rad[::2])
    assert np.array_equal(log.position_rad, recorded.position_rad[::2])


@pytest.mark.parametrize(
    ("stamps", "message"),
    [
        (np.delete(_grid_ns(1000), [300, 301, 302]), "no message for 4 ms after t = 0.299000 s"),
        (FIRST_STAMP_NS + np.arange(100, dtype=np.int64) * 20_000_000, "no message for 20 ms"),
    ],
    ids=["three dropped", "50 Hz"],
)
def test_a_gap_beyond_the_tolerance_exits_2_naming_the_topic_and_the_time(
    tmp_path: Path, stamps: np.ndarray, message: str
) -> None:
    bag = write_bag(tmp_path / "bag", _sine_log(stamps), Recording(stamp_ns=stamps))
    result = CliRunner().invoke(app, ["identify", str(bag), "--scenario", ELBOW])
    assert result.exit_code == 2, result.output
    lines = [line for line in result.output.splitlines() if line.strip()]
    assert len(lines) == 1, result.output
    assert message in lines[0] and CONTROLLER_STATE_TOPIC in lines[0]
    assert f"tolerance is {MAX_GAP_PERIODS:g} control periods" in lines[0]


BAG_HAS = f"the bag has: {CONTROLLER_STATE_TOPIC} ({CONTROLLER_STATE})"


@pytest.mark.parametrize(
    ("flags", "message"),
    [
        (["--joint", "wrist"], "has no joint 'wrist' (it has: shoulder, elbow)"),
        (["--controller-state-topic", "/arm/controller_state"], "no topic /arm/controller_state"),
        (["--joint-states-topic", "/joint_states"], "no topic /joint_states"),
        (["--joint-states-topic", "/a", "--controller-state-topic", "/b"], "not both"),
    ],
)
def test_a_missing_topic_or_joint_exits_2_with_one_line_naming_it(
    tmp_path: Path, flags: list[str], message: str
) -> None:
    bag = write_bag(tmp_path / "bag", _sine_log(_grid_ns(1000)))
    result = CliRunner().invoke(app, ["identify", str(bag), "--scenario", ELBOW, *flags])
    assert result.exit_code == 2, result.output
    lines = [line for line in result.output.splitlines() if line.strip()]
    assert len(lines) == 1 and message in lines[0], result.output
    if "topic" in message:
        assert BAG_HAS in lines[0]


def _without_definitions(bag: Path, ros_distro: str | None) -> None:
    """The bag as humble's rosbag2 writes sqlite3: no message definitions, no type
    hashes, and (humble) no ros_distro in metadata.yaml."""
    with sqlite3.connect(bag / "sqlite3.db3") as db:
        db.execute("DELETE FROM message_definitions")
    metadata = yaml.safe_load((bag / "metadata.yaml").read_text())
    info = metadata["rosbag2_bagfile_information"]
    info.pop("ros_distro", None)
    if ros_distro is not None:
        info["ros_distro"] = ros_distro
    for topic in info["topics_with_message_count"]:
        topic["topic_metadata"]["type_description_hash"] = ""
    (bag / "metadata.yaml").write_text(yaml.safe_dump(metadata))


def test_a_bag_without_definitions_is_decoded_as_its_distro_s(tmp_path: Path) -> None:
    """A humble controller state (with the deprecated desired and actual), its
    definitions removed: decoded by humble's layout; named jazzy, refused in one line."""
    log = _sine_log(_grid_ns(1000))
    bag = write_bag(tmp_path / "sqlite3", log, Recording(distro="humble"))
    _without_definitions(bag, None)
    got = read_log(bag, STEP_S, ELBOW_TOPICS)
    assert isinstance(got, RobotLog)
    assert np.array_equal(got.reference_rad, log.reference_rad)
    _without_definitions(bag, "jazzy")
    with pytest.raises(LogError, match="controller_state: a message does not decode"):
        read_log(bag, STEP_S, ELBOW_TOPICS)
    _without_definitions(bag, "foxy")
    with pytest.raises(LogError, match="recorded on 'foxy'"):
        read_log(bag, STEP_S, ELBOW_TOPICS)


def test_humble_s_legacy_state_topic_gives_desired_and_actual(tmp_path: Path) -> None:
    """humble's JTC also publishes ~/state, the same type with only the deprecated
    desired and actual filled: read from those."""
    log = _sine_log(_grid_ns(1000))
    legacy = Recording(distro="humble", legacy_state=True, topic="/arm/state")
    bag = write_bag(tmp_path / "bag", log, legacy)
    got = read_log(bag, STEP_S, BagTopics(joint="elbow", controller_state="/arm/state"))
    assert isinstance(got, RobotLog)
    assert np.array_equal(got.reference_rad, log.reference_rad)
    assert np.array_equal(got.position_rad, log.position_rad)


def test_joint_states_without_effort_are_refused_naming_the_joint(tmp_path: Path) -> None:
    t = np.arange(1000) * STEP_S
    log = TorqueLog("x", t, 0.1 * np.sin(4 * np.pi * t), np.ones(1000))
    bag = write_bag(tmp_path / "bag", log, Recording(effort=False))
    message = r"/joint_states at stamp 1700000000.123456789 s: no position or effort for 'elbow'"
    with pytest.raises(LogError, match=message):
        read_log(bag, STEP_S, ELBOW_TOPICS)


def test_a_folder_that_is_not_a_bag_is_named(tmp_path: Path) -> None:
    with pytest.raises(LogError, match="not a rosbag2 recording"):
        read_log(tmp_path, STEP_S)


def test_metrics_of_a_recorded_bag_equal_those_of_its_csv(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The step response of test_cli's recorded CSV, as the controller's state."""
    from gaintune.cli import main

    t = np.arange(0.0, 3.0, 1e-3)
    ref = np.where(t < 0.5, 0.0, 1.0)
    y = np.where(t < 0.5, 0.0, 1.0 - np.exp(-(t - 0.5) / 0.2))
    csv = tmp_path / "log.csv"
    np.savetxt(csv, np.column_stack([t, ref, y]), delimiter=",", header="t,ref,y", comments="")
    recorded = RobotLog("step", t, y, ref)
    shuffled = np.random.default_rng(2).permutation(t.size)
    bag = write_bag(tmp_path / "bag", recorded, Recording(storage="mcap", stored_order=shuffled))
    stamps_t, stamps_ref, stamps_y = read_bag_recording(bag, ELBOW_TOPICS)
    assert np.allclose(stamps_t, t, atol=1e-12)
    assert np.array_equal(stamps_ref, ref) and np.array_equal(stamps_y, y)
    assert main(["metrics", "--csv", str(csv), "--json"]) == 0
    from_csv = json.loads(capsys.readouterr().out)
    assert main(["metrics", "--bag", str(bag), "--joint", "elbow", "--json"]) == 0
    assert json.loads(capsys.readouterr().out) == pytest.approx(from_csv)
    assert main(["metrics", "--bag", str(bag)]) == 2
    assert "names 2 joints (shoulder, elbow); give --joint" in capsys.readouterr().err
    assert main(["metrics", "--bag", str(bag), "--csv", str(csv)]) == 2
    assert "one of them" in capsys.readouterr().err
