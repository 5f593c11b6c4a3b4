"""Joint by joint: every moving joint its own gains, each tuned with the others held;
checkpointed across joints; one gain block per joint in the YAML."""

from __future__ import annotations

import shutil
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from gaintune.sim.cache import source_hash
from gaintune.sim.errors import InputError
from gaintune.sim.runner import simulate
from gaintune.sim.scenario import Scenario
from gaintune.tuner.best_gains import best_gain_document, dump_yaml, parse_best_gains
from gaintune.tuner.checkpoint import (
    CheckpointError,
    FileCheckpoint,
    MemoryCheckpoint,
    StageState,
)
from gaintune.tuner.results import IterationRecord, TuneResult
from gaintune.tuner.spec import TuneSpec
from gaintune.tuner.study import StudyError, study_from_mapping
from gaintune.tuner.tuning import run_tuning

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
        assert gains[joint] == result.joint_results[joint].best_gains
    # iterations count across the joints: 3 per joint
    assert [h.iteration for h in result.history] == [1, 2, 3, 4, 5, 6]
    assert spec().total_iterations == 6
    # the elbow's run held the shoulder at its tuned gains: re-simulating that, with the
    # elbow's, gives the elbow's J, and the shoulder's J was on the defaults of the elbow
    held = Scenario.model_validate(ARM).replace(
        joint="elbow_joint", fixed_gains={"shoulder_lift_joint": gains["shoulder_lift_joint"]}
    )
    elbow_j = simulate(held, "pid", gains["elbow_joint"]).objective[0]
    assert elbow_j == pytest.approx(result.joint_results["elbow_joint"].objective, rel=1e-12)
    # and its search improved on its first iteration (8 particles x 3 iterations need not
    # beat the default gains: with friction through the mass matrix they do not here)
    elbow_best = [h.best_objective for h in result.history[3:]]
    assert elbow_best[-1] == pytest.approx(elbow_j, rel=1e-12) and elbow_j < elbow_best[0]


def test_an_interrupt_in_the_second_joints_first_iteration_keeps_the_first_joint(
    uninterrupted: TuneResult,
) -> None:
    """Nothing of the elbow is kept (its first iteration abandoned, never checkpointed):
    the run ends with the shoulder's result, and the resume ends as if never stopped."""
    store = MemoryCheckpoint()
    seen: list[int] = []
    stopped = run_tuning(
        spec(),
        store,
        on_iteration=lambda r: seen.append(r.iteration),
        interrupt=lambda: len(seen) >= 3,
    )
    assert stopped.stopped_early and seen == [1, 2, 3] and store.saves == 3
    assert stopped.joint_results is not None and list(stopped.joint_results) == JOINTS[:1]
    assert [h.iteration for h in stopped.history] == [1, 2, 3]
    resumed = run_tuning(spec(), store, resume=True)
    assert resumed.joint_results == uninterrupted.joint_results
    assert [h.best_objective for h in resumed.history] == [
        h.best_objective for h in uninterrupted.history
    ]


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
    assert store.state.stage.joint == "elbow_joint"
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


# A checkpoint the version before the stages exchanged records (53a9db5) wrote, its
# stage a dict: the run of `spec()` stopped after its fourth iteration, in the elbow. How
# it was written, from that version's tree (`git archive 53a9db5`), with
# `PYTHONPATH=. python -c ...`: run_tuning(spec(), FileCheckpoint(PATH), on_iteration=
# lambda r: seen.append(r.iteration), should_stop=lambda: len(seen) >= 4)
PREVIOUS_VERSION_CHECKPOINT = (
    Path(__file__).parent / "checkpoints" / "joint_by_joint_53a9db5.pickle"
)
WRITTEN_ON_SIMULATOR = "c308ff7dcfc7a240"  # `sim.cache.source_hash()` at 53a9db5


def test_a_staged_checkpoint_of_the_previous_version_resumes_or_is_refused_by_its_fingerprint(
    uninterrupted: TuneResult, tmp_path: Path
) -> None:
    """Its stage is read as a StageState; it resumes to the uninterrupted result while the
    simulator's sources are those it was written with, and is refused after they change
    (its fingerprint), as any checkpoint of another simulator is."""
    path = tmp_path / "run.checkpoint"
    shutil.copy(PREVIOUS_VERSION_CHECKPOINT, path)
    store = FileCheckpoint(path)
    state = store.load()
    assert state is not None and isinstance(state.stage, StageState)
    assert state.stage.joint == "elbow_joint" and state.stage.offset == 3
    assert list(state.stage.per_joint) == JOINTS[:1] and state.iteration == 1
    assert [h.iteration for h in state.stage.history] == [1, 2, 3]
    assert all(isinstance(h, IterationRecord) for h in (*state.history, *state.stage.history))
    if source_hash() != WRITTEN_ON_SIMULATOR:  # the simulator changed since
        with pytest.raises(CheckpointError, match="belongs to another run"):
            run_tuning(spec(), store, resume=True)
        return
    assert uninterrupted.joint_results is not None
    shoulder = state.stage.per_joint["shoulder_lift_joint"]
    assert shoulder == uninterrupted.joint_results["shoulder_lift_joint"]
    resumed = run_tuning(spec(), store, resume=True)
    assert resumed.joint_results == uninterrupted.joint_results
    assert [h.best_objective for h in resumed.history] == [
        h.best_objective for h in uninterrupted.history
    ]


def test_the_yaml_holds_one_block_per_joint(uninterrupted: TuneResult) -> None:
    """(ros2_control's file of a ros2_pid block per joint: tests/test_ros2_control.py)"""
    document = best_gain_document(uninterrupted)
    assert document["strategy"] == "joint_by_joint"
    best = parse_best_gains(dump_yaml(document), "test")
    assert list(best.gains) == JOINTS
    for joint in JOINTS:
        assert best.gains[joint] == uninterrupted.joint_results[joint].best_gains


def test_joint_by_joint_needs_arm_scenarios() -> None:
    with pytest.raises(StudyError, match="joint_by_joint tunes arm scenarios"):
        study_from_mapping(
            {"scenarios": [{"name": "j"}], "controllers": ["pid"], "strategy": "joint_by_joint"},
            "test",
            Path("."),
        )


def per_joint_spec(**changes: Any) -> TuneSpec:
    return spec(strategy="per_joint", **changes)


def test_per_joint_gains_simulate_as_each_joint_holding_its_own() -> None:
    """(B, J, n_gains) in one batch against the same gains given as `fixed_gains` (one
    run per candidate), joint by joint to the bit."""
    from gaintune.sim.controllers import get_controller

    pid = get_controller("pid")
    rng = np.random.default_rng(0)
    shoulder = pid.gain_matrix({"kp": rng.uniform(2e3, 2e4, 3), "kd": rng.uniform(50, 500, 3)})
    elbow = pid.gain_matrix({"kp": rng.uniform(500, 5e3, 3), "kd": rng.uniform(20, 200, 3)})
    scenario = Scenario.model_validate(ARM)
    batch = simulate(scenario, "pid", np.stack([shoulder, elbow], axis=1))
    for b in range(3):
        held = scenario.replace(
            fixed_gains={"shoulder_lift_joint": dict(zip(pid.gain_names, shoulder[b], strict=True))}
        )
        alone = simulate(held, "pid", elbow[b][None, :])
        assert batch.joints is not None and alone.joints is not None
        for joint in JOINTS:
            for key, values in alone.joints[joint].metrics.items():
                np.testing.assert_array_equal(batch.joints[joint].metrics[key][b], values[0])
    with pytest.raises(InputError, match="need mode: arm"):
        simulate(Scenario(), "pid", np.stack([shoulder, elbow], axis=1))


def test_per_joint_tunes_joints_x_gains_with_per_joint_bounds() -> None:
    result = run_tuning(per_joint_spec(search_space={"pid": {"elbow_joint.kp": {"high": 5000.0}}}))
    assert result.space.names == [f"{j}.{g}" for j in JOINTS for g in ("kp", "ki", "kd")]
    document = best_gain_document(result)
    assert document["strategy"] == "per_joint"
    gains = document["gains"]
    assert list(gains) == JOINTS and gains["shoulder_lift_joint"] != gains["elbow_joint"]
    assert gains["elbow_joint"]["kp"] <= 5000.0
    # the file's scenario holds the other joint at its gains: it re-simulates exactly
    best = parse_best_gains(dump_yaml(document), "test")
    held = best.scenarios["arm-step"]
    assert held.fixed_gains == {"shoulder_lift_joint": gains["shoulder_lift_joint"]}
    again = simulate(held, "pid", best.joint_gains("elbow_joint")).sample(0)
    assert again == document["scenarios"]["arm-step"]["metrics"]


def test_per_joint_refuses_what_it_cannot_tune() -> None:
    with pytest.raises(StudyError, match="unknown gain.*wrist_1_joint.kp"):
        per_joint_spec(search_space={"pid": {"wrist_1_joint.kp": {"high": 10.0}}})
    held = {**ARM, "fixed_gains": {"shoulder_lift_joint": {"kp": 1000.0}}}
    with pytest.raises(StudyError, match="holds shoulder_lift_joint by fixed_gains"):
        spec(strategy="per_joint", scenarios=[held])
