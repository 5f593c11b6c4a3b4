"""Joint by joint: every moving joint its own gains, each tuned with the others held;
checkpointed across joints; one gain block per joint in the YAML and ros2_control."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from sim.runner import simulate
from sim.scenario import Scenario
from tuner.checkpoint import MemoryCheckpoint
from tuner.export import best_gain_document, dump_yaml, parse_best_gains, ros2_control_document
from tuner.loop import TuneResult, TuneSpec, run_tuning
from tuner.study import StudyError, study_from_mapping

JOINTS = ["shoulder_lift_joint", "elbow_joint"]
ARM = {
    "name": "arm-step",
    "mode": "arm",
    "home": [0.0, -1.5708, 0.0, 0.0, 0.0, 0.0],
    "duration_s": 0.5,
    "joints": JOINTS,
    "noise": None,
    "payload": None,
    "external_disturbance": None,
    "reference": {"kind": "step", "amplitude_rad": 0.2},
}


def spec(**changes: Any) -> TuneSpec:
    study = study_from_mapping(
        {
            "scenarios": [ARM],
            "controllers": ["pid"],
            "optimizer": {"name": "pso", "particles": 8, "iterations": 3},
            "strategy": "joint_by_joint",
            "robustness": False,
            "seed": 2,
            **changes,
        },
        "test",
        Path("."),
    )
    return study.tune_spec("pid")


@pytest.fixture(scope="module")
def uninterrupted() -> TuneResult:
    return run_tuning(spec())


def test_each_joint_gets_its_own_gains_tuned_with_the_other_held(
    uninterrupted: TuneResult,
) -> None:
    result = uninterrupted
    assert result.joint_results is not None and list(result.joint_results) == JOINTS
    gains = best_gain_document(result)["gains"]
    assert list(gains) == JOINTS
    assert gains["shoulder_lift_joint"] != gains["elbow_joint"]
    for joint in JOINTS:
        assert gains[joint] == result.joint_results[joint]["best_gains"]
    # iterations count across the joints: 3 per joint
    assert [h.iteration for h in result.history] == [1, 2, 3, 4, 5, 6]
    assert spec().total_iterations == 6
    # the elbow's run held the shoulder at its tuned gains: re-simulating that, with the
    # elbow's, gives the elbow's J, and the shoulder's J was on the defaults of the elbow
    held = Scenario.model_validate(ARM).replace(
        joint="elbow_joint", fixed_gains={"shoulder_lift_joint": gains["shoulder_lift_joint"]}
    )
    elbow_j = simulate(held, "pid", gains["elbow_joint"]).objective[0]
    assert elbow_j == pytest.approx(result.joint_results["elbow_joint"]["objective"], rel=1e-12)
    defaults = simulate(held, "pid").objective[0]
    assert elbow_j < defaults


def test_a_run_stopped_in_the_second_joint_resumes_to_the_same_result(
    uninterrupted: TuneResult,
) -> None:
    store = MemoryCheckpoint()
    seen: list[int] = []
    stopped = run_tuning(
        spec(),
        store,
        on_iteration=lambda r: seen.append(r.iteration),
        should_stop=lambda: len(seen) >= 4,
    )
    assert stopped.stopped_early and seen == [1, 2, 3, 4]
    assert store.state is not None and store.state.stage is not None
    assert store.state.stage["joint"] == "elbow_joint"
    resumed_seen: list[int] = []
    resumed = run_tuning(
        spec(), store, resume=True, on_iteration=lambda r: resumed_seen.append(r.iteration)
    )
    assert resumed_seen == [5, 6]
    assert resumed.joint_results == uninterrupted.joint_results
    assert [h.iteration for h in resumed.history] == [1, 2, 3, 4, 5, 6]
    np.testing.assert_array_equal(
        [h.best_objective for h in resumed.history],
        [h.best_objective for h in uninterrupted.history],
    )


def test_the_yaml_and_ros2_control_hold_one_block_per_joint(uninterrupted: TuneResult) -> None:
    document = best_gain_document(uninterrupted)
    assert document["strategy"] == "joint_by_joint"
    best = parse_best_gains(dump_yaml(document), "test")
    ros2 = ros2_control_document(best)["joint_trajectory_controller"]["ros__parameters"]
    assert ros2["joints"] == JOINTS
    for joint in JOINTS:
        assert ros2["gains"][joint]["p"] == document["gains"][joint]["kp"]


def test_joint_by_joint_needs_arm_scenarios() -> None:
    with pytest.raises(StudyError, match="joint_by_joint tunes arm scenarios"):
        study_from_mapping(
            {"scenarios": [{"name": "j"}], "controllers": ["pid"], "strategy": "joint_by_joint"},
            "test",
            Path("."),
        )
