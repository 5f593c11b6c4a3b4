"""The tuning loop on real scenarios: improvement, exact resume, study files, YAML."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

import gaintune.tuner.executor
from gaintune.sim.runner import simulate
from gaintune.tuner.best_gains import read_best_gains, write_best_gains
from gaintune.tuner.checkpoint import CheckpointError, FileCheckpoint, MemoryCheckpoint
from gaintune.tuner.results import IterationRecord
from gaintune.tuner.spec import TuneSpec
from gaintune.tuner.study import Study, StudyError, load_study, study_from_mapping
from gaintune.tuner.tuning import NothingTunedError, run_tuning
from tests.conftest import ROOT

STUDY = {
    "name": "tiny",
    "scenarios": [
        {
            "name": "step",
            "home": [0.0, -1.5708, 0.0, 0.0, 0.0, 0.0],
            "duration_s": 1.5,
            "reference": {"kind": "step", "amplitude_rad": 0.3},
            "noise": {"position_snr_db": 124, "velocity_snr_db": 74, "seed": 2},
        },
        {
            "name": "disturbed",
            "home": [0.0, -1.5708, 0.0, 0.0, 0.0, 0.0],
            "duration_s": 2.0,
            "reference": {"kind": "step", "amplitude_rad": 0.1},
            "friction": {"feedforward_fraction": 0.0},
            "external_disturbance": {"t0_s": 0.8, "t1_s": 0.8},
        },
    ],
    "optimizer": {"name": "pso", "particles": 12, "iterations": 8},
    "objective": {"weights": {"chattering": 0.1}},
    "seed": 5,
}


def tiny(**changes: object) -> Study:
    return study_from_mapping({**STUDY, **changes}, "tiny.yaml", ROOT)


class KilledError(Exception):
    """Stands for a process killed right after a checkpoint was written."""


def history_without_time(records: list[IterationRecord]) -> list[tuple[float, ...]]:
    return [
        (r.iteration, r.best_objective, r.iteration_best, r.mean_objective, r.failed)
        for r in records
    ]


@pytest.mark.parametrize("optimizer", ["pso", "cmaes"])
def test_a_killed_run_resumes_to_exactly_the_uninterrupted_result(
    optimizer: str, tmp_path: Path
) -> None:
    spec = tiny().tune_spec("dosmc", optimizer=optimizer)
    whole = run_tuning(spec)

    def crash_after_three(record: IterationRecord) -> None:
        if record.iteration == 3:
            raise KilledError

    store = FileCheckpoint(tmp_path / "run.checkpoint")
    with pytest.raises(KilledError):
        run_tuning(spec, store, on_iteration=crash_after_three)
    resumed = run_tuning(spec, FileCheckpoint(tmp_path / "run.checkpoint"), resume=True)
    assert resumed.best_gains == whole.best_gains
    assert resumed.best_objective == whole.best_objective
    assert history_without_time(resumed.history) == history_without_time(whole.history)


def test_a_checkpoint_of_another_run_is_refused(tmp_path: Path) -> None:
    store = FileCheckpoint(tmp_path / "run.checkpoint")
    run_tuning(tiny().tune_spec("pid", iterations=2), store)
    with pytest.raises(CheckpointError, match="another run"):
        run_tuning(tiny().tune_spec("pid", iterations=4, seed=99), store, resume=True)
    # the same run with a larger budget continues
    longer = run_tuning(tiny().tune_spec("pid", iterations=4), store, resume=True)
    assert [h.iteration for h in longer.history] == [1, 2, 3, 4]


def test_stop_request_ends_after_the_current_iteration() -> None:
    result = run_tuning(tiny().tune_spec("smc"), should_stop=lambda: True)
    assert result.stopped_early and result.iterations_done == 1


def test_an_interrupt_inside_an_iteration_abandons_it_and_the_resume_is_exact(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Interrupted after the first chunk of the third iteration: no other chunk of it
    runs, it is neither kept nor checkpointed, the result is the best of two iterations
    (without margins), and the resume ends exactly where an uninterrupted run does."""
    monkeypatch.setattr(gaintune.tuner.executor, "interruptible_chunk_steps", lambda work: 5_000)
    ran: list[int] = []
    score_chunk = gaintune.tuner.executor.score_chunk

    def counted(*args: object, **named: Any) -> object:
        ran.append(1)
        return score_chunk(*args, **named)  # type: ignore[arg-type]

    monkeypatch.setattr(gaintune.tuner.executor, "score_chunk", counted)
    spec = tiny().tune_spec("pid", iterations=4, particles=40)  # 3 slices a scenario
    whole = run_tuning(spec, interrupt=lambda: False)  # in chunks, never interrupted
    chunks_per_iteration = len(ran) // 4
    assert chunks_per_iteration > 2 and whole.robustness is not None
    assert history_without_time(whole.history) == history_without_time(run_tuning(spec).history)

    ran.clear()
    store = MemoryCheckpoint()
    done: list[int] = []
    stopped = run_tuning(
        spec,
        store,
        on_iteration=lambda record: done.append(record.iteration),
        interrupt=lambda: len(done) == 2 and len(ran) > 2 * chunks_per_iteration,
    )
    assert len(ran) == 2 * chunks_per_iteration + 1  # one chunk of the third iteration
    assert done == [1, 2] and store.saves == 2
    assert stopped.stopped_early and stopped.iterations_done == 2
    assert stopped.robustness is None  # margins take long; an interrupt wants it over
    assert history_without_time(stopped.history) == history_without_time(whole.history[:2])
    resumed = run_tuning(spec, store, resume=True)
    assert resumed.best_gains == whole.best_gains
    assert resumed.best_objective == whole.best_objective
    assert history_without_time(resumed.history) == history_without_time(whole.history)


def test_an_interrupt_before_any_iteration_finished_leaves_nothing_to_keep() -> None:
    store = MemoryCheckpoint()
    with pytest.raises(NothingTunedError):
        run_tuning(tiny().tune_spec("pid", iterations=2), store, interrupt=lambda: True)
    assert store.saves == 0


def test_same_seed_same_result_other_seed_other_result() -> None:
    a = run_tuning(tiny().tune_spec("ladrc", iterations=3))
    b = run_tuning(tiny().tune_spec("ladrc", iterations=3))
    c = run_tuning(tiny().tune_spec("ladrc", iterations=3, seed=6))
    assert a.best_gains == b.best_gains
    assert a.best_gains != c.best_gains


@pytest.mark.parametrize("controller", ["pid", "smc", "ladrc", "dosmc"])
def test_tuned_gains_beat_the_defaults_on_the_nominal_study(controller: str) -> None:
    study = load_study(ROOT / "studies" / "examples" / "quick.yaml")
    spec = study.tune_spec(controller, iterations=6, particles=12)
    result = run_tuning(spec)
    defaults = np.mean(
        [simulate(sc, controller, weights=spec.weights).objective[0] for sc in spec.scenarios]
    )
    assert result.best_objective < defaults
    assert result.history[-1].best_objective <= result.history[0].best_objective


def test_nsga2_reports_a_pareto_front_in_physical_units() -> None:
    result = run_tuning(tiny().tune_spec("pid", optimizer="nsga2", iterations=4))
    assert result.pareto
    for member in result.pareto:
        assert set(member) == {"gains", "rise_time_s", "overshoot_pct", "steady_state_error_deg"}
        assert member["rise_time_s"] > 0.0


def test_yaml_round_trip_reproduces_the_metrics(tmp_path: Path) -> None:
    spec = tiny().tune_spec("pid", iterations=3)
    result = run_tuning(spec)
    path = write_best_gains(result, tmp_path / "pid.yaml", "tiny")
    best = read_best_gains(path)
    assert best.controller == "pid"
    document = yaml.safe_load(path.read_text())
    assert document["provenance"]["scenario_hash"] == spec.scenario_hash()
    assert document["provenance"]["seed"] == 5
    for name, scenario in best.scenarios.items():
        again = simulate(
            scenario, "pid", best.joint_gains(str(scenario.joint)), weights=spec.weights
        ).sample()
        assert again == best.metrics[name]


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"controllers": ["lqr"]}, "controllers: 'lqr' is not registered"),
        ({"optimizer": {"name": "annealing"}}, "optimizer.name: .*not registered"),
        ({"optimizer": {"iterations": 0}}, "optimizer.iterations"),
        ({"scenarios": []}, "scenarios"),
        ({"search_space": {"pid": {"kp": {"low": 50.0, "high": 5.0}}}}, "low"),
        ({"search_space": {"pid": {"kq": {"fixed": 1.0}}}}, "unknown gain"),
        ({"scenarios": [{"duration_s": -1}]}, r"scenarios.0: duration_s"),
        ({"scenarios": ["missing.yaml"]}, "no such file"),
        ({"objective": {"aggregate": "median"}}, "objective.aggregate"),
        ({"seeed": 3}, "seeed"),
    ],
)
def test_bad_studies_name_the_file_and_field(changes: dict[str, object], message: str) -> None:
    with pytest.raises(StudyError, match=message) as info:
        tiny(**changes)
    assert "tiny.yaml" in str(info.value)


def test_spec_refuses_a_zero_budget() -> None:
    with pytest.raises(ValueError, match="iterations"):
        TuneSpec("pid", tiny().scenarios, iterations=0)


@pytest.mark.parametrize(
    "path",
    sorted((ROOT / "studies").rglob("*.yaml")),
    ids=lambda p: str(p.relative_to(ROOT / "studies")),
)
def test_every_shipped_study_and_scenario_file_loads(path: Path) -> None:
    from gaintune.sim.runner import check_scenario
    from gaintune.sim.scenario import load_scenario

    if path.parent.name == "scenarios":
        check_scenario(load_scenario(path))
    else:
        study = load_study(path)
        assert study.scenarios and study.spec.controllers


def test_a_checkpoint_of_the_dict_format_is_read_and_anything_else_refused(
    tmp_path: Path,
) -> None:
    import pickle

    from gaintune.tuner.checkpoint import CheckpointError, FileCheckpoint, RunState

    state = {
        "fingerprint": "abc",
        "iteration": 3,
        "optimizer": {},
        "history": [],
        "best_unit": np.zeros(2),
        "best_objective": 1.5,
        "elapsed_s": 0.2,
    }
    older = tmp_path / "older.checkpoint"
    older.write_bytes(pickle.dumps(state))
    loaded = FileCheckpoint(older).load()
    assert isinstance(loaded, RunState) and loaded.iteration == 3 and loaded.fingerprint == "abc"
    assert loaded.stage is None and loaded.offset == 0
    other = tmp_path / "other.checkpoint"
    other.write_bytes(pickle.dumps({"fingerprint": "abc"}))
    with pytest.raises(CheckpointError, match="not a gaintune checkpoint"):
        FileCheckpoint(other).load()


def test_a_stage_of_the_dict_format_is_read_as_a_stage_state(tmp_path: Path) -> None:
    """Before `StageState`, a staged run's checkpoint held its stage as a dict of the
    same fields (`tests/tuner/test_joints.py` resumes one the previous version wrote);
    a stage missing any of them is refused."""
    import pickle

    from gaintune.tuner.checkpoint import CheckpointError, FileCheckpoint, RunState, StageState
    from gaintune.tuner.results import JointResult

    record = IterationRecord(
        iteration=1,
        best_objective=2.0,
        iteration_best=2.0,
        mean_objective=3.0,
        failed=0,
        elapsed_s=0.1,
    )
    shoulder = {"best_gains": {"kp": 10.0}, "objective": 2.0, "scenarios": {}, "iterations_done": 1}
    stage = {
        "joint": "elbow_joint",
        "offset": 1,
        "held": {"shoulder_lift_joint": {"kp": 10.0}, "elbow_joint": {"kp": 5.0}},
        "per_joint": {"shoulder_lift_joint": shoulder},
        "history": [record],
    }
    state = RunState(
        fingerprint="abc",
        iteration=0,
        optimizer={},
        history=[],
        best_unit=np.zeros(2),
        best_objective=np.inf,
        elapsed_s=0.0,
    )
    state.stage = stage  # type: ignore[assignment]  # as the previous version held it
    older = tmp_path / "older.checkpoint"
    older.write_bytes(pickle.dumps(state))
    loaded = FileCheckpoint(older).load()
    assert loaded is not None and loaded.stage == StageState(
        joint="elbow_joint",
        offset=1,
        held=stage["held"],  # type: ignore[arg-type]
        per_joint={"shoulder_lift_joint": JointResult(**shoulder)},  # type: ignore[arg-type]
        history=(record,),
    )
    assert loaded.offset == 1
    del stage["offset"]
    older.write_bytes(pickle.dumps(state))
    with pytest.raises(CheckpointError, match="not a gaintune checkpoint"):
        FileCheckpoint(older).load()
