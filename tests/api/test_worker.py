"""A worker in-process on a real SQLite database: jobs whose checkpoint it cannot resume."""

from __future__ import annotations

import datetime as dt
import pickle
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from sqlalchemy import update

from gaintune.api.db import Database, upgrade_schema
from gaintune.api.leased_jobs import LeaseLostError, Progress
from gaintune.api.models import JobState, utcnow
from gaintune.api.schemas import JobCreate
from gaintune.api.settings import Settings
from gaintune.api.specs import build_spec
from gaintune.api.store import JobStore
from gaintune.api.worker import Worker
from gaintune.tuner.tuning import run_tuning
from tests.clocks import MonotonicClock

REQUEST = {
    "controller": "pid",
    "scenarios": [
        {"name": "tiny", "duration_s": 0.3, "reference": {"kind": "step", "amplitude_rad": 0.1}}
    ],
    "iterations": 3,
    "particles": 4,
    "seed": 2,
}


@pytest.mark.parametrize(
    "stale_checkpoint",
    [
        pickle.dumps({"fingerprint": "written by an older version", "iteration": 1}),
        b"not a pickle at all",
    ],
    ids=["other-fingerprint", "unreadable"],
)
def test_a_job_whose_checkpoint_cannot_be_resumed_starts_over_and_succeeds(
    tmp_path: Path, stale_checkpoint: bytes
) -> None:
    """As after an upgrade while the job ran: the job is not lost, and its result is the
    one an uninterrupted run of the same request gives."""
    url = f"sqlite:///{tmp_path / 'jobs.sqlite'}"
    upgrade_schema(url)
    db = Database(url)
    store = JobStore(db)
    job, _ = store.create(REQUEST, "pid", "pso", 3)
    # the old worker claimed it and saved iteration 1 an hour ago, on a minute's lease:
    # expired for the new worker's (real) clock, without sleeping past it
    old_worker = JobStore(db, clock=lambda: utcnow() - dt.timedelta(hours=1))
    assert old_worker.claim("old-worker", 60, 3) is not None
    old_worker.save_progress(
        job.id, "old-worker", 60, Progress(1, 9.0, {"iteration": 1}, stale_checkpoint)
    )

    settings = Settings(db_url=url, data_dir=tmp_path)
    worker = Worker(settings, "new-worker")
    assert worker.run_one()
    done = store.get(job.id)
    assert done.state == JobState.SUCCEEDED, done.error
    assert done.attempts == 2
    assert [h["iteration"] for h in done.history] == [1, 2, 3]
    uninterrupted = run_tuning(build_spec(JobCreate.model_validate(REQUEST), settings.studies_dir))
    assert done.result is not None
    assert done.result["best_gains"] == uninterrupted.best_gains
    assert done.result["best_objective"] == uninterrupted.best_objective
    worker.db.dispose()
    db.dispose()


def claimed_by(
    tmp_path: Path, worker_id: str, clock: Callable[[], float] = time.monotonic
) -> tuple[JobStore, Worker, str]:
    """A job of REQUEST claimed by an in-process worker that has not started it yet."""
    url = f"sqlite:///{tmp_path / 'jobs.sqlite'}"
    upgrade_schema(url)
    store = JobStore(Database(url))
    job, _ = store.create(REQUEST, "pid", "pso", 3)
    worker = Worker(Settings(db_url=url, data_dir=tmp_path, max_job_seconds=60), worker_id, clock)
    assert store.claim(worker_id, 30, 3) is not None
    return store, worker, job.id


def test_a_job_cancelled_as_it_was_claimed_runs_no_iteration(tmp_path: Path) -> None:
    """The cancel flag is read before the first chunk and between every two: the job ends
    cancelled without a finished iteration, so without a result."""
    store, worker, job_id = claimed_by(tmp_path, "w")
    store.cancel(job_id)
    worker.process(store.get(job_id))
    job = store.get(job_id)
    assert job.state == JobState.CANCELLED, job.error
    assert job.iteration == 0 and job.history == [] and job.result is None
    assert job.lease_owner is None
    worker.db.dispose()
    store.db.dispose()


def test_the_deadline_is_looked_at_inside_the_first_iteration(tmp_path: Path) -> None:
    """GAINTUNE_MAX_JOB_SECONDS passed before the first chunk: failed, nothing run."""
    readings = [0.0]  # the attempt starts at 0 s; every later reading is an hour on

    def clock() -> float:
        return readings.pop() if readings else 3600.0

    store, worker, job_id = claimed_by(tmp_path, "w", clock)
    worker.process(store.get(job_id))
    job = store.get(job_id)
    assert job.state == JobState.FAILED
    assert job.error is not None and "reached after 0 of 3 iterations" in job.error
    assert job.iteration == 0 and job.result is None
    worker.db.dispose()
    store.db.dispose()


def test_a_worker_told_to_stop_gives_its_job_back_before_any_chunk(tmp_path: Path) -> None:
    """Shutting down (SIGTERM, or the serving process gone): the job goes back to the
    queue at once with nothing of its iteration kept, for the next claim to run it."""
    store, worker, job_id = claimed_by(tmp_path, "w")
    worker.stopping.set()
    worker.process(store.get(job_id))
    job = store.get(job_id)
    assert job.state == JobState.QUEUED and job.lease_owner is None
    assert job.iteration == 0 and job.checkpoint is None
    worker.db.dispose()
    store.db.dispose()


def test_a_worker_whose_lease_was_taken_over_leaves_inside_the_iteration(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Another worker takes the job over during the first chunk: the next heartbeat (due
    when the test moves the worker's clock) finds the lease gone, and no other chunk of
    the iteration runs (16 of its 48 candidates simulated)."""
    import threading

    import gaintune.tuner.executor
    from gaintune.api.models import Job

    url = f"sqlite:///{tmp_path / 'jobs.sqlite'}"
    upgrade_schema(url)
    store = JobStore(Database(url))
    job, _ = store.create({**REQUEST, "particles": 48}, "pid", "pso", 3)  # 3 slices
    # the lease thread polls every 50 ms of real time; its clock says when a heartbeat
    # is due, and only the test moves it
    settings = Settings(db_url=url, data_dir=tmp_path, heartbeat_seconds=0.05)
    clock = MonotonicClock()
    worker = Worker(settings, "w", clock)
    assert store.claim("w", 30, 3) is not None
    monkeypatch.setattr(gaintune.tuner.executor, "interruptible_chunk_steps", lambda work: 1)
    refused = threading.Event()
    heartbeat = JobStore.heartbeat

    def watched(self: JobStore, *args: object) -> bool:
        try:
            return heartbeat(self, *args)  # type: ignore[arg-type]
        except LeaseLostError:
            refused.set()
            raise

    monkeypatch.setattr(JobStore, "heartbeat", watched)
    ran: list[int] = []
    score_chunk = gaintune.tuner.executor.score_chunk

    def first_chunk_taken_over(*args: object, **named: Any) -> object:
        ran.append(len(args[2]))  # type: ignore[arg-type]  # the chunk's candidates
        if len(ran) == 1:  # as if w had stalled past its lease and "other" claimed it
            with store.db.session() as s:
                s.execute(update(Job).where(Job.id == job.id).values(lease_owner="other"))
            clock.advance(settings.heartbeat_seconds)
            assert refused.wait(30), "no heartbeat noticed the takeover"
        return score_chunk(*args, **named)  # type: ignore[arg-type]

    monkeypatch.setattr(gaintune.tuner.executor, "score_chunk", first_chunk_taken_over)
    worker.process(store.get(job.id))
    assert ran == [16]
    left = store.get(job.id)
    assert left.lease_owner == "other" and left.state == JobState.RUNNING
    assert left.iteration == 0 and left.checkpoint is None
    worker.db.dispose()
    store.db.dispose()
