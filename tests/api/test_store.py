"""The job queue's guarantees, one suite run on SQLite and on PostgreSQL."""

from __future__ import annotations

import threading
import types
import uuid
from pathlib import Path

import pytest

from gaintune.api.ids import MIN_ID_PREFIX
from gaintune.api.leased_jobs import LeaseLostError, Progress
from gaintune.api.models import JobState
from gaintune.api.store import (
    AmbiguousJobIdError,
    IdempotencyConflictError,
    JobNotFoundError,
    JobStateError,
    JobStore,
    QuotaExceededError,
)
from gaintune.sim.errors import InputError
from tests.clocks import UtcClock


def submit(store: JobStore, n: int = 1) -> list[str]:
    return [
        store.create({"controller": "pid", "study": "examples/quick"}, "pid", "pso", 4)[0].id
        for _ in range(n)
    ]


def progress(iteration: int) -> Progress:
    return Progress(iteration, 1.0 / iteration, {"iteration": iteration}, b"state")


def test_jobs_are_claimed_oldest_first_and_only_once(store: JobStore) -> None:
    first, second = submit(store, 2)
    a = store.claim("worker-a", 30, 3)
    b = store.claim("worker-b", 30, 3)
    assert a is not None and b is not None
    assert (a.id, b.id) == (first, second)
    assert a.state == JobState.RUNNING and a.lease_owner == "worker-a" and a.attempts == 1
    assert store.claim("worker-c", 30, 3) is None


def test_concurrent_claims_never_share_a_job(store: JobStore) -> None:
    ids = set(submit(store, 30))
    claimed: list[str] = []
    lock = threading.Lock()

    def claim_all(worker: str) -> None:
        while (job := store.claim(worker, 30, 3)) is not None or len(claimed) < len(ids):
            if job is not None:
                with lock:
                    claimed.append(job.id)
            elif len(claimed) >= len(ids):
                return

    threads = [threading.Thread(target=claim_all, args=(f"w{i}",)) for i in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(60)
    assert sorted(claimed) == sorted(ids)  # each exactly once


def test_an_expired_lease_is_taken_over_and_the_old_worker_locked_out(store: JobStore) -> None:
    clock = UtcClock()
    store = JobStore(store.db, clock)
    (job_id,) = submit(store)
    assert store.claim("old", 0.2, 3) is not None
    store.save_progress(job_id, "old", 0.2, progress(1))
    clock.advance(0.1)
    assert store.claim("new", 30, 3) is None  # still the old worker's
    clock.advance(0.2)  # its lease, renewed at the progress, has now expired
    taken = store.claim("new", 30, 3)
    assert taken is not None and taken.id == job_id and taken.attempts == 2
    assert store.load_checkpoint(job_id) == b"state"  # the new worker resumes from it
    with pytest.raises(LeaseLostError):
        store.heartbeat(job_id, "old", 30)
    with pytest.raises(LeaseLostError):
        store.save_progress(job_id, "old", 30, progress(2))
    with pytest.raises(LeaseLostError):
        store.finish(job_id, "old", JobState.SUCCEEDED, result={})
    store.finish(job_id, "new", JobState.SUCCEEDED, result={"ok": True}, gains_yaml="x: 1")
    done = store.get(job_id)
    assert done.state == JobState.SUCCEEDED and done.result == {"ok": True}


def test_a_job_that_keeps_losing_its_worker_fails_with_the_reason(store: JobStore) -> None:
    clock = UtcClock()
    store = JobStore(store.db, clock)
    (job_id,) = submit(store)
    for attempt in range(2):
        assert store.claim(f"w{attempt}", 0.05, 2) is not None
        clock.advance(0.1)
    assert store.claim("w-last", 30, 2) is None
    job = store.get(job_id)
    assert job.state == JobState.FAILED and "lost 2 times" in (job.error or "")


def test_progress_history_is_idempotent_per_iteration(store: JobStore) -> None:
    (job_id,) = submit(store)
    store.claim("w", 30, 3)
    for i in (1, 2, 2, 3):  # iteration 2 saved twice (retried after a crash)
        store.save_progress(job_id, "w", 30, progress(i))
    job = store.get(job_id)
    assert [h["iteration"] for h in job.history] == [1, 2, 3]
    assert job.iteration == 3 and job.best_objective == pytest.approx(1 / 3)


def test_cancel_queued_running_and_finished(store: JobStore) -> None:
    queued, running = submit(store, 2)
    assert store.cancel(queued).state == JobState.CANCELLED
    store.claim("w", 30, 3)
    job = store.cancel(running)
    assert job.state == JobState.RUNNING and job.cancel_requested
    assert store.heartbeat(running, "w", 30) is True  # the worker sees the request
    with pytest.raises(JobStateError):
        store.cancel(queued)
    with pytest.raises(JobNotFoundError):
        store.cancel("no-such-job")


def test_a_cancel_is_final_when_its_worker_is_lost_or_gives_the_job_back(
    store: JobStore,
) -> None:
    """Cancel requested, then the worker dies (its lease runs out) or gives the job back
    (shutting down): no claim takes the job again, and the next claim marks it
    cancelled, keeping the history its worker saved."""
    given_back, lost = submit(store, 2)
    assert store.claim("w1", 30, 3) is not None
    assert store.claim("w2", -1.0, 3) is not None  # a lease already run out: w2 is dead
    store.save_progress(lost, "w2", -1.0, progress(1))
    assert store.cancel(lost).cancel_requested and store.cancel(given_back).cancel_requested
    store.release(given_back, "w1")
    assert store.claim("w3", 30, 3) is None
    for job_id in (lost, given_back):
        job = store.get(job_id)
        assert job.state == JobState.CANCELLED and job.finished_at is not None
        assert job.attempts == 1 and job.lease_owner is None
    assert [h["iteration"] for h in store.get(lost).history] == [1]
    with pytest.raises(JobStateError):
        store.cancel(lost)
    assert store.cancel_requested(lost) and not store.cancel_requested("no-such-job")


def test_release_puts_a_job_back_in_the_queue(store: JobStore) -> None:
    (job_id,) = submit(store)
    store.claim("w", 30, 3)
    store.release(job_id, "w")
    again = store.claim("w2", 30, 3)
    assert again is not None and again.id == job_id


def test_list_filters_and_paginates(store: JobStore) -> None:
    ids = submit(store, 5)
    store.cancel(ids[0])
    jobs, count = store.list(JobState.QUEUED, 0, 2)
    assert count == 4 and len(jobs) == 2
    _, total = store.list(None, 0, 50)
    assert total == 5


def test_racing_submissions_of_one_idempotency_key_store_one_job(store: JobStore) -> None:
    from concurrent.futures import ThreadPoolExecutor

    request = {"controller": "pid", "study": "examples/quick", "seed": 1}

    def submit(_: int) -> tuple[str, bool]:
        job, created = store.create(request, "pid", "pso", 4, idempotency_key="race-1")
        return job.id, created

    with ThreadPoolExecutor(8) as pool:
        outcomes = list(pool.map(submit, range(16)))
    assert len({job_id for job_id, _ in outcomes}) == 1
    assert sum(created for _, created in outcomes) == 1
    assert store.counts()["queued"] == 1
    with pytest.raises(IdempotencyConflictError, match="another request"):
        store.create({**request, "seed": 2}, "pid", "pso", 4, idempotency_key="race-1")


def test_finished_jobs_are_deleted_and_pruned_by_age_never_live_ones(store: JobStore) -> None:
    import datetime as dt

    from sqlalchemy import update

    from gaintune.api.models import Job

    old, recent, live = submit(store, 3)
    for job_id in (old, recent):
        store.cancel(job_id)
    with pytest.raises(JobStateError, match="cancel it before deleting it"):
        store.delete(live)
    month_ago = dt.datetime.now(dt.UTC).replace(tzinfo=None) - dt.timedelta(days=31)
    with store.db.session() as s:
        s.execute(update(Job).where(Job.id == old).values(finished_at=month_ago))
    assert store.prune(dt.timedelta(days=30)) == 1
    with pytest.raises(JobNotFoundError):
        store.get(old)
    assert store.get(recent).state == JobState.CANCELLED
    assert store.get(live).state == JobState.QUEUED  # queued: never pruned
    store.delete(recent)
    with pytest.raises(JobNotFoundError):
        store.delete(recent)


def test_fifty_racing_submissions_against_a_quota_of_ten_store_ten(store: JobStore) -> None:
    """The count and the insert under the client's lock: released together by a barrier,
    no two submissions can both see nine."""
    barrier = threading.Barrier(50)
    outcomes: list[str] = []

    def submit(i: int) -> None:
        barrier.wait()
        try:
            store.create({"seed": i}, "pid", "pso", 4, client="address:192.0.2.9", quota=10)
            outcomes.append("created")
        except QuotaExceededError:
            outcomes.append("refused")

    threads = [threading.Thread(target=submit, args=(i,)) for i in range(50)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    assert outcomes.count("created") == 10 and outcomes.count("refused") == 40
    assert store.active_count("address:192.0.2.9") == 10
    assert store.active_count("address:192.0.2.10") == 0  # a quota per client


def test_a_submission_naming_a_robot_deleted_meanwhile_is_refused(store: JobStore) -> None:
    """The robot is looked for under its lock, in the transaction that stores the job
    (`RobotStore.delete` takes the same lock to check the jobs and delete)."""
    with pytest.raises(InputError, match="was deleted"):
        store.create({"robot": "0" * 64}, "pid", "pso", 4, robot_id="0" * 64)
    assert store.list()[1] == 0


def submit_with_ids(store: JobStore, monkeypatch: pytest.MonkeyPatch, *ids: str) -> None:
    """Jobs stored under chosen ids: two random uuid4s rarely share a 4-digit prefix."""
    chosen = iter(uuid.UUID(i) for i in ids)
    monkeypatch.setattr(
        "gaintune.api.store.uuid", types.SimpleNamespace(uuid4=lambda: next(chosen))
    )
    submit(store, len(ids))
    monkeypatch.undo()


def test_a_job_is_found_by_its_id_or_a_prefix_only_it_has(
    store: JobStore, monkeypatch: pytest.MonkeyPatch
) -> None:
    first, second = "abcd1234-0000-4000-8000-000000000001", "abcd5678-0000-4000-8000-000000000002"
    submit_with_ids(store, monkeypatch, first, second)
    assert store.resolve(first) == first
    assert store.resolve("abcd1") == first
    assert store.resolve("ABCD5678") == second  # ids are printed lower case; either is fine
    with pytest.raises(AmbiguousJobIdError, match=r"^job_id: 'abcd' is ambiguous"):
        store.resolve("abcd")
    with pytest.raises(JobNotFoundError):
        store.resolve("abce")
    with pytest.raises(JobNotFoundError):
        store.resolve("abcd_%")  # no LIKE wildcards: not an id's characters at all
    with pytest.raises(InputError, match=f"^job_id: 'abc' is too short.*{MIN_ID_PREFIX}"):
        store.resolve("abc")


def test_gaintune_db_upgrade_creates_the_schema_and_the_app_factory_does_not(
    tmp_path: Path,
) -> None:
    """Migrations run by `gaintune db upgrade` (and serve's start), never by create_app."""
    import sqlalchemy as sa

    from gaintune.api.main import create_app
    from gaintune.api.settings import Settings
    from gaintune.cli import main

    def tables(url: str) -> set[str]:
        engine = sa.create_engine(url)
        try:
            return set(sa.inspect(engine).get_table_names())
        finally:
            engine.dispose()

    upgraded = f"sqlite:///{tmp_path / 'upgraded.sqlite'}"
    assert main(["db", "upgrade", "--db", upgraded]) == 0
    assert main(["db", "upgrade", "--db", upgraded]) == 0  # idempotent
    assert {"jobs", "robots", "alembic_version"} <= tables(upgraded)
    untouched = f"sqlite:///{tmp_path / 'untouched.sqlite'}"
    create_app(Settings(db_url=untouched, data_dir=tmp_path))
    assert tables(untouched) == set()
