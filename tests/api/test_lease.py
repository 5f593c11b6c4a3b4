"""The lease a worker holds while it runs a job, on a clock the test moves: a heartbeat
falls due, a lease is taken over, the database stays unreachable for a lease period,
each when the test says so. `Lease.look` is one poll of its thread; the tests call it
themselves, and one test watches the thread make the same calls."""

from __future__ import annotations

import datetime as dt
from collections.abc import Iterator
from pathlib import Path

import pytest
from sqlalchemy import select, update

from gaintune.api.db import Database, StorageError, upgrade_schema
from gaintune.api.lease import Lease
from gaintune.api.models import Job
from gaintune.api.settings import Settings
from gaintune.api.store import JobStore
from tests.clocks import MonotonicClock, UtcClock
from tests.server import wait_until

HEARTBEAT_S = 5.0
LEASE_S = 30.0


class WatchedStore(JobStore):
    """The job store, counting the heartbeats that reached it; `unreachable` makes every
    read and write fail as a database that went away does."""

    def __init__(self, db: Database, clock: UtcClock) -> None:
        super().__init__(db, clock)
        self.utc_clock = clock  # the lease's expiry, in the database's time
        self.heartbeats = 0
        self.unreachable = False

    def heartbeat(self, job_id: str, worker: str, lease_s: float) -> bool:
        if self.unreachable:
            raise StorageError("the database is unreachable")
        self.heartbeats += 1
        return super().heartbeat(job_id, worker, lease_s)

    def cancel_requested(self, job_id: str) -> bool:
        if self.unreachable:
            raise StorageError("the database is unreachable")
        return super().cancel_requested(job_id)


@pytest.fixture
def store(tmp_path: Path) -> Iterator[WatchedStore]:
    url = f"sqlite:///{tmp_path / 'jobs.sqlite'}"
    upgrade_schema(url)
    db = Database(url)
    yield WatchedStore(db, UtcClock())
    db.dispose()


def claimed(store: WatchedStore) -> str:
    """A job claimed by worker "w" on a LEASE_S lease."""
    job, _ = store.create({"controller": "pid", "study": "examples/quick"}, "pid", "pso", 4)
    assert store.claim("w", LEASE_S, 3) is not None
    return job.id


def lease_of(store: WatchedStore, job_id: str, clock: MonotonicClock, tmp_path: Path) -> Lease:
    settings = Settings(data_dir=tmp_path, heartbeat_seconds=HEARTBEAT_S, lease_seconds=LEASE_S)
    return Lease(store, job_id, "w", settings, clock=clock)


def expires_at(store: WatchedStore, job_id: str) -> dt.datetime:
    with store.db.session() as s:
        expiry = s.scalar(select(Job.lease_expires_at).where(Job.id == job_id))
    assert expiry is not None, f"job {job_id} holds no lease"
    return expiry


def test_the_lease_is_renewed_when_a_heartbeat_is_due_and_only_then(
    store: WatchedStore, tmp_path: Path
) -> None:
    job_id = claimed(store)
    clock = MonotonicClock()
    lease = lease_of(store, job_id, clock, tmp_path)
    claimed_until = expires_at(store, job_id)
    clock.advance(HEARTBEAT_S - 0.1)
    assert lease.look() and store.heartbeats == 0  # the claim's lease still holds
    assert expires_at(store, job_id) == claimed_until
    clock.advance(0.1)
    store.utc_clock.advance(HEARTBEAT_S)
    assert lease.look() and store.heartbeats == 1
    assert expires_at(store, job_id) == claimed_until + dt.timedelta(seconds=HEARTBEAT_S)
    clock.advance(HEARTBEAT_S - 0.1)
    assert lease.look() and store.heartbeats == 1  # due a heartbeat after the renewal
    clock.advance(0.1)
    assert lease.look() and store.heartbeats == 2
    assert not lease.lost and not lease.should_stop()


def test_a_cancel_is_read_at_every_look_between_the_heartbeats(
    store: WatchedStore, tmp_path: Path
) -> None:
    job_id = claimed(store)
    clock = MonotonicClock()
    lease = lease_of(store, job_id, clock, tmp_path)
    assert lease.look() and not lease.cancel_requested
    store.cancel(job_id)
    assert lease.look() and lease.cancel_requested and lease.should_stop()
    assert store.heartbeats == 0 and not lease.lost


def test_a_cancel_requested_as_the_job_was_claimed_is_seen_on_entry(
    store: WatchedStore, tmp_path: Path
) -> None:
    job_id = claimed(store)
    store.cancel(job_id)
    lease = lease_of(store, job_id, MonotonicClock(), tmp_path)
    assert lease.should_stop()  # before any look: the job runs nothing


def test_a_lease_taken_over_is_lost_at_the_next_heartbeat(
    store: WatchedStore, tmp_path: Path
) -> None:
    job_id = claimed(store)
    clock = MonotonicClock()
    lease = lease_of(store, job_id, clock, tmp_path)
    with store.db.session() as s:  # as if "w" had stalled and "other" claimed the job
        s.execute(update(Job).where(Job.id == job_id).values(lease_owner="other"))
    assert lease.look() and not lease.lost  # a cancel read does not ask who holds it
    clock.advance(HEARTBEAT_S)
    assert not lease.look()
    assert lease.lost and lease.should_stop()


def test_a_database_unreachable_for_a_whole_lease_period_loses_the_lease(
    store: WatchedStore, tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    """Someone else may hold the job by then; until then the worker carries on."""
    job_id = claimed(store)
    clock = MonotonicClock()
    lease = lease_of(store, job_id, clock, tmp_path)
    claimed_at = clock()
    store.unreachable = True
    while clock() + HEARTBEAT_S <= claimed_at + LEASE_S:
        clock.advance(HEARTBEAT_S)
        assert lease.look() and not lease.lost, f"lost after {clock() - claimed_at:g} s"
    assert "heartbeat failed for job" in caplog.text
    clock.advance(0.1)  # a lease period and a little since the last renewal (the claim)
    assert not lease.look()
    assert lease.lost and lease.should_stop()
    assert "no renewal for a lease period" in caplog.text


def test_the_lease_thread_heartbeats_on_its_clock_until_the_lease_is_left(
    store: WatchedStore, tmp_path: Path
) -> None:
    """The thread polls (every heartbeat, at most a second, of real time) and renews
    only when its clock says a heartbeat is due; leaving the lease stops it."""
    job_id = claimed(store)
    clock = MonotonicClock()
    settings = Settings(data_dir=tmp_path, heartbeat_seconds=0.05, lease_seconds=LEASE_S)
    with Lease(store, job_id, "w", settings, clock=clock) as lease:
        assert store.heartbeats == 0
        clock.advance(0.05)
        wait_until(lambda: store.heartbeats == 1, "the thread's heartbeat", 30)
        assert not lease.should_stop()
    assert not lease._thread.is_alive()
    assert store.heartbeats == 1  # the clock never moved again
