"""Where the closed loops run: chunks cover the work once, any chunking and any executor
give the local result to the bit, a lost Dask worker costs nothing, a lost scheduler
fails the attempt clearly and the queue resumes the job from its checkpoint.

The cluster tests run a real `distributed.LocalCluster` with worker processes (or the
real `dask scheduler` and `dask worker` commands) on loopback.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import gaintune.tuner.executor
from gaintune.sim.controllers import get_controller
from gaintune.sim.errors import InputError
from gaintune.tuner.dask_executor import DaskExecutor
from gaintune.tuner.evaluate import Evaluation, Evaluator
from gaintune.tuner.executor import (
    LANES,
    ExecutorError,
    IterationInterruptedError,
    LocalExecutor,
    Work,
    plan_chunks,
)
from gaintune.tuner.executor_config import ExecutorConfig, dask_config
from gaintune.tuner.results import TuneResult
from gaintune.tuner.space import search_space
from gaintune.tuner.spec import TuneSpec
from gaintune.tuner.study import StudyError, study_from_mapping
from gaintune.tuner.survival import Survival
from gaintune.tuner.tuning import run_tuning
from tests.server import free_port, migrated_app, wait_until

ROOT = Path(__file__).resolve().parents[2]
NOISY_STEP = {
    "duration_s": 0.4,
    "reference": {"kind": "step", "amplitude_rad": 0.2},
    "noise": {"position_snr_db": 80, "velocity_snr_db": 60, "seed": 3},
}
SINE = {"name": "sine", "duration_s": 0.3, "reference": {"kind": "sine", "period_s": 0.25}}
MATRIX = [
    {**NOISY_STEP, "name": "step", "vary": {"inertia_mismatch": [0.7, 1.0, 1.4]}},
    {**SINE, "vary": {"control_delay_steps": [0, 1]}},
]
CONSTRAINTS = {"delay_margin_steps": {"min": 1}, "saturated_fraction": {"max": 0.5}}


def small_study(**extra: Any) -> Any:
    data = {
        "scenarios": MATRIX,
        "constraints": CONSTRAINTS,
        "optimizer": {"particles": 37, "iterations": 3},
        "seed": 4,
        "robustness": False,
        **extra,
    }
    return study_from_mapping(data, "test", ROOT / "studies")


def evaluator(executor: Any, controller: str = "dosmc") -> Evaluator:
    study = small_study()
    spec = replace(study.tune_spec(controller), aggregate="cvar", cvar_fraction=0.3)
    return Evaluator.of(spec, search_space(get_controller(controller), spec.search_space), executor)


def points(n: int, dims: int, seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).random((n, dims))


def assert_same(a: Evaluation, b: Evaluation) -> None:
    for name in ("objective", "per_scenario", "components", "violation", "aggregated"):
        assert np.array_equal(getattr(a, name), getattr(b, name), equal_nan=True), name


def assert_same_run(a: TuneResult, b: TuneResult) -> None:
    assert a.best_gains == b.best_gains and a.best_objective == b.best_objective
    assert [(h.best_objective, h.mean_objective, h.failed) for h in a.history] == [
        (h.best_objective, h.mean_objective, h.failed) for h in b.history
    ]
    assert a.scenario_metrics == b.scenario_metrics


def test_chunks_cover_every_scenario_and_candidate_once_within_their_size() -> None:
    spec = small_study().tune_spec("pid")
    scenarios = spec.scenarios
    for n in (1, 16, 37, 100):
        gains = np.zeros((n, 3))
        work = Work(
            controller="pid",
            scenarios=scenarios,
            gains=gains,
            weights=spec.weights,
            constraints=spec.constraints,
            survival=Survival(),
        )
        for chunk_steps in (1_000, 30_000, 200_000, 10**9):
            seen = np.zeros((len(scenarios), n), dtype=int)
            for chunk in plan_chunks(work, chunk_steps):
                assert chunk.start % 16 == 0 and chunk.start < chunk.stop <= n
                for i in chunk.scenarios:
                    seen[i, chunk.start : chunk.stop] += 1
            assert np.all(seen == 1), (n, chunk_steps)
        assert len(plan_chunks(work, 10**9)) == 1  # everything fits one chunk


@pytest.mark.parametrize("chunk_steps", [1_000, 9_000, 40_000, 150_000])
def test_any_chunking_scores_to_the_bit_what_one_batch_per_scenario_does(
    chunk_steps: int,
) -> None:
    whole = evaluator(LocalExecutor())
    chunked = evaluator(LocalExecutor(chunk_steps=chunk_steps))
    unit = points(37, whole.space.dims)
    reference = whole.evaluate(unit)
    assert np.any(reference.violation > 0) and np.any(reference.violation == 0)
    assert_same(chunked.evaluate(unit), reference)


def test_an_interrupt_after_the_first_chunk_runs_no_other_chunk(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """The local executor asks before every chunk; the answer True stops the iteration
    there, so no chunk after it runs, and asked nothing the scores are the one batch's."""
    ran: list[int] = []
    score_chunk = gaintune.tuner.executor.score_chunk

    def counted(*args: Any, **named: Any) -> Any:
        ran.append(len(args[2]))  # the chunk's candidates
        return score_chunk(*args, **named)

    monkeypatch.setattr(gaintune.tuner.executor, "score_chunk", counted)
    chunked = evaluator(LocalExecutor(chunk_steps=9_000))
    unit = points(37, chunked.space.dims)
    work = Work(
        controller="dosmc",
        scenarios=chunked.scenarios,
        gains=unit,
        weights=chunked.weights,
        constraints=chunked.constraints,
        survival=Survival(),
    )
    assert len(plan_chunks(work, 9_000)) > 3
    with pytest.raises(IterationInterruptedError, match="after 1 of"):
        chunked.evaluate(unit, interrupt=lambda: len(ran) >= 1)
    assert len(ran) == 1
    ran.clear()
    reference = evaluator(LocalExecutor()).evaluate(unit)
    assert_same(chunked.evaluate(unit, interrupt=lambda: False), reference)
    assert len(ran) == 1 + len(plan_chunks(work, 9_000))  # the reference, then each chunk


def test_an_interruptible_batch_is_cut_into_chunks_of_whole_lanes_for_each_thread(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Without `chunk_steps`, an interrupt is asked every INTERRUPT_CHUNK_STEPS control
    steps a thread, however many candidates an iteration has, and each slice of a
    scenario keeps every kernel thread busy (LANES candidates each)."""
    from gaintune.sim.parallel import kernel_threads

    monkeypatch.setattr(gaintune.tuner.executor, "INTERRUPT_CHUNK_STEPS", 1_000)
    asked: list[int] = []
    whole = evaluator(LocalExecutor())
    unit = points(200, whole.space.dims)
    reference = whole.evaluate(unit)
    assert_same(whole.evaluate(unit, interrupt=lambda: bool(asked.append(1))), reference)
    work = Work(
        controller="dosmc",
        scenarios=whole.scenarios,
        gains=unit,
        weights=whole.weights,
        constraints=whole.constraints,
        survival=Survival(),
    )
    chunks = plan_chunks(work, gaintune.tuner.executor.interruptible_chunk_steps(work))
    assert len(asked) == len(chunks) > 2
    for chunk in chunks:
        width = chunk.stop - chunk.start
        assert chunk.stop == 200 or width >= LANES * kernel_threads()  # or the rest


def test_interruptible_chunks_are_measured_in_physics_steps() -> None:
    """Ten physics substeps a control step: chunks of a tenth of the control steps."""
    from gaintune.sim.scenario import Scenario

    def chunk_steps(substeps: int) -> int:
        scenario = Scenario(name="s", duration_s=0.1, physics_substeps=substeps)
        work = Work(
            controller="pid",
            scenarios=(scenario,),
            gains=np.zeros((64, 3)),
            weights=small_study().tune_spec("pid").weights,
            constraints=(),
            survival=Survival(),
        )
        return gaintune.tuner.executor.interruptible_chunk_steps(work)

    assert chunk_steps(1) == 10 * chunk_steps(10)


def test_scheduler_addresses_and_executor_blocks_are_checked() -> None:
    with pytest.raises(InputError, match="--dask: 'localhost:8786' is not a scheduler"):
        dask_config("localhost:8786")
    assert dask_config("tcp://10.0.0.5:8786").scheduler == "tcp://10.0.0.5:8786"
    with pytest.raises(StudyError, match="scheduler"):
        small_study(executor={"kind": "dask"})
    with pytest.raises(StudyError, match="scheduler"):
        small_study(executor={"kind": "dask", "scheduler": "8786"})
    study = small_study(executor={"kind": "dask", "scheduler": "tcp://h:8786", "chunk_steps": 5000})
    spec = study.tune_spec("pid")
    assert spec.executor == ExecutorConfig("dask", "tcp://h:8786", 5000)
    # where the loops run is not part of the run's identity: a checkpoint resumes anywhere
    assert spec.fingerprint() == small_study().tune_spec("pid").fingerprint()


def test_the_command_line_refuses_a_bad_address_in_one_line(tmp_path: Path) -> None:
    command = [sys.executable, "-m", "gaintune", "tune", "studies/examples/quick.yaml"]
    done = subprocess.run(
        [*command, "--controller", "pid", "--out", str(tmp_path / "g.yaml"), "--dask", "nope"],
        capture_output=True,
        text=True,
        cwd=ROOT,
    )
    assert done.returncode == 2
    assert done.stderr.strip().splitlines() == [
        "error: --dask: 'nope' is not a scheduler address (tcp://host:8786)"
    ]


def test_the_command_line_on_an_unreachable_scheduler_says_so_and_keeps_the_checkpoint(
    tmp_path: Path,
) -> None:
    address = f"tcp://127.0.0.1:{free_port()}"
    out = tmp_path / "g.yaml"
    command = [sys.executable, "-m", "gaintune", "tune", "studies/examples/quick.yaml"]
    done = subprocess.run(
        [
            *command,
            "--controller",
            "pid",
            "--out",
            str(out),
            "--iterations",
            "2",
            "--dask",
            address,
        ],
        capture_output=True,
        text=True,
        cwd=ROOT,
        env={**os.environ, "GAINTUNE_DASK_RETRIES": "1", "GAINTUNE_DASK_TIMEOUT_SECONDS": "1"},
        timeout=120,
    )
    assert done.returncode == 1, done.stderr
    last = done.stderr.strip().splitlines()[-1]
    assert last.startswith(f"error: executor: the Dask scheduler at {address} is unreachable")
    assert last.endswith("; the checkpoint is kept: rerun with --resume")
    assert not out.exists()


def test_an_unreachable_scheduler_fails_after_its_retries_naming_it() -> None:
    address = f"tcp://127.0.0.1:{free_port()}"
    waits: list[float] = []
    executor = DaskExecutor(
        address, retries=2, backoff_s=0.1, connect_timeout_s=1.0, sleep=waits.append
    )
    remote = evaluator(executor)
    start = time.monotonic()
    with pytest.raises(ExecutorError, match=f"scheduler at {address} is unreachable after 3"):
        remote.evaluate(points(4, remote.space.dims))
    assert waits == [0.1, 0.2]  # the doubling backoff between the three attempts
    # a hang guard on the three 1 s connection timeouts (the default is 10 s each)
    assert time.monotonic() - start < 20


# -- on a cluster -------------------------------------------------------------------------


@pytest.fixture(scope="module")
def cluster() -> Iterator[Any]:
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    ) as local:
        yield local


def worker_chose_its_cache() -> bool:
    import gaintune.sim.cache

    return bool(gaintune.sim.cache._chosen)


def kernels_built() -> int:
    import gaintune.sim.runner

    return int(gaintune.sim.runner.kernel_for.cache_info().misses)


def tuned(spec: TuneSpec, executor: ExecutorConfig | None = None) -> TuneResult:
    return run_tuning(spec if executor is None else replace(spec, executor=executor))


@pytest.mark.slow
def test_a_run_on_a_cluster_is_the_local_run_whatever_the_chunks_and_workers(
    cluster: Any,
) -> None:
    from distributed import Client

    spec = small_study().tune_spec("ladrc")
    local = tuned(spec)
    for chunk_steps in (5_000, 60_000, 10**8):
        assert_same_run(tuned(spec, dask_config(cluster.scheduler_address, chunk_steps)), local)
    with Client(cluster.scheduler_address) as client:
        # each worker chose its kernel cache folder (the plugin) and built ladrc's kernel
        # once, for every chunk of the three runs
        assert all(client.run(worker_chose_its_cache).values())
        assert set(client.run(kernels_built).values()) == {1}
    cluster.scale(1)
    cluster.wait_for_workers(1)
    try:
        assert_same_run(tuned(spec, dask_config(cluster.scheduler_address, 5_000)), local)
    finally:
        cluster.scale(2)
        cluster.wait_for_workers(2)


@pytest.mark.slow
def test_a_worker_killed_mid_iteration_changes_nothing(cluster: Any) -> None:
    executor = DaskExecutor(cluster.scheduler_address, chunk_steps=3_000)
    remote = evaluator(executor)
    unit = points(80, remote.space.dims, seed=9)
    reference = evaluator(LocalExecutor()).evaluate(unit)
    client = executor.client()
    client.wait_for_workers(2)
    before = client.run(os.getpid)
    outcome: dict[str, Any] = {}
    thread = threading.Thread(target=lambda: outcome.update(e=remote.evaluate(unit)))
    thread.start()
    busy: list[str] = []  # the workers holding chunks, as last read

    def both_busy() -> bool:
        busy[:] = [w for w, tasks in client.processing().items() if tasks]
        return len(busy) == 2

    wait_until(both_busy, "both workers busy with chunks", 120, poll_s=0.005)
    victim = busy[0]
    os.kill(before[victim], signal.SIGKILL)
    assert thread.is_alive(), "the iteration ended before the worker was killed"
    thread.join(300)
    assert "e" in outcome, "the evaluation did not finish"
    assert_same(outcome["e"], reference)
    client.wait_for_workers(2, timeout=60)  # the nanny started a new worker process
    assert before[victim] not in client.run(os.getpid).values()
    executor.close()


@pytest.mark.slow
def test_an_interrupt_cancels_the_chunks_still_on_the_cluster(cluster: Any) -> None:
    """Asked as soon as the chunks are submitted, True cancels them and abandons the
    iteration; asked nothing (False), the cluster's scores are the local ones."""
    executor = DaskExecutor(cluster.scheduler_address, chunk_steps=3_000)
    remote = evaluator(executor)
    unit = points(80, remote.space.dims, seed=9)
    with pytest.raises(IterationInterruptedError, match=r"[1-9]\d* of \d+ chunks cancelled"):
        remote.evaluate(unit, interrupt=lambda: True)
    reference = evaluator(LocalExecutor()).evaluate(unit)
    assert_same(remote.evaluate(unit, interrupt=lambda: False), reference)
    executor.close()


def dask_command(*args: str) -> subprocess.Popen[bytes]:
    return subprocess.Popen(
        [sys.executable, "-m", "distributed.cli." + args[0], *args[1:]],
        cwd=ROOT,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )


class Scheduler:
    """`dask scheduler` and one `dask worker` on a fixed loopback port."""

    def __init__(self, port: int) -> None:
        self.address = f"tcp://127.0.0.1:{port}"
        self.scheduler = dask_command("dask_scheduler", "--port", str(port), "--no-dashboard")
        self.worker = dask_command(
            "dask_worker", self.address, "--nthreads", "1", "--no-dashboard", "--no-nanny"
        )
        from distributed import Client

        with Client(self.address, timeout=60) as client:
            client.wait_for_workers(1, timeout=60)

    def kill(self) -> None:
        for process in (self.scheduler, self.worker):
            process.kill()
            process.wait(30)


@pytest.mark.slow
def test_a_lost_scheduler_fails_the_attempt_and_the_queue_resumes_the_job(
    tmp_path: Path,
) -> None:
    pytest.importorskip("distributed")
    from fastapi.testclient import TestClient

    from gaintune.api.schemas import JobCreate
    from gaintune.api.settings import Settings
    from gaintune.api.specs import build_spec
    from gaintune.api.worker import Worker

    port = free_port()
    cluster = Scheduler(port)
    settings = Settings(
        data_dir=tmp_path,
        db_url=f"sqlite:///{tmp_path / 'jobs.sqlite'}",
        dask_scheduler=cluster.address,
        dask_retries=1,
        dask_backoff_seconds=0.2,
        dask_timeout_seconds=2.0,
    )
    body = {
        "controller": "pid",
        "scenarios": MATRIX,
        "constraints": CONSTRAINTS,
        "iterations": 40,
        "particles": 24,
        "seed": 6,
        "robustness": False,
    }
    try:
        with TestClient(migrated_app(settings)) as api:
            job_id = api.post("/jobs", json=body).json()["id"]
            worker = Worker(settings, "test-worker")
            attempt = threading.Thread(target=worker.run_one)
            attempt.start()
            wait_until(
                lambda: api.get(f"/jobs/{job_id}").json()["progress"]["iteration"] >= 2,
                "the job's second iteration on the cluster",
                120,
                explain=lambda: f"the job: {api.get(f'/jobs/{job_id}').json()}",
            )
            cluster.kill()
            attempt.join(120)
            job = api.get(f"/jobs/{job_id}").json()
            assert job["state"] == "queued" and job["attempts"] == 1, job
            done = job["progress"]["iteration"]
            assert 2 <= done < 40  # the checkpoint the next attempt resumes from
            cluster = Scheduler(port)  # the scheduler is back
            assert worker.run_one()
            job = api.get(f"/jobs/{job_id}").json()
            assert job["state"] == "succeeded" and job["attempts"] == 2, job
            result = api.get(f"/jobs/{job_id}/result").json()
        local = run_tuning(build_spec(JobCreate.model_validate(body), settings.studies_dir))
        assert result["best_gains"] == local.best_gains
        assert result["best_objective"] == local.best_objective
    finally:
        cluster.kill()


def test_a_scheduler_that_never_answers_fails_the_job_once_its_attempts_are_spent(
    tmp_path: Path,
) -> None:
    pytest.importorskip("distributed")
    from fastapi.testclient import TestClient

    from gaintune.api.settings import Settings
    from gaintune.api.worker import Worker

    address = f"tcp://127.0.0.1:{free_port()}"
    settings = Settings(
        data_dir=tmp_path,
        db_url=f"sqlite:///{tmp_path / 'jobs.sqlite'}",
        dask_scheduler=address,
        dask_retries=0,
        dask_timeout_seconds=1.0,
        max_attempts=2,
    )
    body = {"controller": "pid", "scenarios": [SINE], "iterations": 2, "particles": 4}
    with TestClient(migrated_app(settings)) as api:
        job_id = api.post("/jobs", json=body).json()["id"]
        worker = Worker(settings, "test-worker")
        assert worker.run_one()
        assert api.get(f"/jobs/{job_id}").json()["state"] == "queued"
        assert worker.run_one()
        job = api.get(f"/jobs/{job_id}").json()
    assert job["state"] == "failed"
    assert job["error"].startswith(
        f"executor: the Dask scheduler at {address} is unreachable after 1 attempts ("
    )
    assert job["error"].endswith("); giving up after 2 attempts")
