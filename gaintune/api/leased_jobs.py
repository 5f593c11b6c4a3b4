"""The worker side of the job queue: claim a job with a lease, then renew it, checkpoint
and finish, each write guarded by the lease (`lease_owner = me AND state = running`), so
a worker whose lease was taken over can no longer touch the job. `JobStore` (the API
side) is built on it."""

from __future__ import annotations

import datetime as dt
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from sqlalchemy import and_, func, or_, select, update
from sqlalchemy.sql.elements import ColumnElement

from gaintune.api.db import Database
from gaintune.api.models import Job, JobState


class LeaseLostError(RuntimeError):
    """Another worker holds the job now; this worker must stop touching it."""


@dataclass(frozen=True)
class Progress:
    iteration: int
    best_objective: float
    history_entry: dict[str, Any]
    checkpoint: bytes


def _unowned(now: dt.datetime) -> ColumnElement[bool]:
    """Queued, or running under a lease that expired (its worker is gone)."""
    return or_(
        Job.state == JobState.QUEUED,
        and_(Job.state == JobState.RUNNING, Job.lease_expires_at < now),
    )


def _claimable(now: dt.datetime) -> ColumnElement[bool]:
    return and_(_unowned(now), Job.cancel_requested.is_(False))


class LeasedJobs:
    """Claim, heartbeat, phase, checkpoint, finish and release, on `db` at `clock`."""

    db: Database
    clock: Callable[[], dt.datetime]

    def get(self, job_id: str) -> Job:  # `JobStore.get`
        raise NotImplementedError

    def claim(self, worker: str, lease_s: float, max_attempts: int) -> Job | None:
        """Take the oldest queued job, or one whose worker's lease expired."""
        now = self.clock()
        self._end_unowned(now, max_attempts)
        with self.db.session() as s:
            pick = select(Job.id).where(_claimable(now)).order_by(Job.created_at).limit(1)
            if not self.db.is_sqlite:
                pick = pick.with_for_update(skip_locked=True)
            job_id = s.scalar(pick)
            if job_id is None:
                return None
            taken = s.execute(
                update(Job)
                .where(Job.id == job_id, _claimable(now))
                .values(
                    state=JobState.RUNNING,
                    lease_owner=worker,
                    lease_expires_at=now + dt.timedelta(seconds=lease_s),
                    attempts=Job.attempts + 1,
                    started_at=func.coalesce(Job.started_at, now),
                )
            )
            if taken.rowcount != 1:  # type: ignore[attr-defined]
                return None  # another worker won the race
        return self.get(job_id)

    def _end_unowned(self, now: dt.datetime, max_attempts: int) -> None:
        """In one transaction, the jobs no worker holds that must not run again: those
        whose cancel was requested end cancelled, with the history and best objective
        their worker saved (no result: nobody computed one); those that lost their
        worker `max_attempts` times end failed."""
        with self.db.session() as s:
            s.execute(
                update(Job)
                .where(_unowned(now), Job.cancel_requested.is_(True))
                .values(
                    state=JobState.CANCELLED,
                    finished_at=now,
                    lease_owner=None,
                    lease_expires_at=None,
                )
            )
            s.execute(
                update(Job)
                .where(
                    Job.state == JobState.RUNNING,
                    Job.lease_expires_at < now,
                    Job.attempts >= max_attempts,
                )
                .values(
                    state=JobState.FAILED,
                    finished_at=now,
                    lease_owner=None,
                    error=f"the worker running this job was lost {max_attempts} times "
                    "(killed or out of memory); giving up",
                )
            )

    def _owned(self, job_id: str, worker: str) -> ColumnElement[bool]:
        return and_(Job.id == job_id, Job.lease_owner == worker, Job.state == JobState.RUNNING)

    def heartbeat(self, job_id: str, worker: str, lease_s: float) -> bool:
        """Renew the lease; True if a cancel was requested. Raises LeaseLostError."""
        expires = self.clock() + dt.timedelta(seconds=lease_s)
        with self.db.session() as s:
            renewed = s.execute(
                update(Job).where(self._owned(job_id, worker)).values(lease_expires_at=expires)
            )
            if renewed.rowcount != 1:  # type: ignore[attr-defined]
                raise LeaseLostError(job_id)
            return bool(s.scalar(select(Job.cancel_requested).where(Job.id == job_id)))

    def set_phase(self, job_id: str, worker: str, phase: str | None) -> None:
        """What the worker holding the lease is doing now (None: iterating)."""
        with self.db.session() as s:
            s.execute(update(Job).where(self._owned(job_id, worker)).values(phase=phase))

    def cancel_requested(self, job_id: str) -> bool:
        """Whether a cancel of the job was requested (False for an unknown job)."""
        with self.db.session() as s:
            return bool(s.scalar(select(Job.cancel_requested).where(Job.id == job_id)))

    def save_progress(self, job_id: str, worker: str, lease_s: float, progress: Progress) -> None:
        """Checkpoint and progress of one finished iteration, under the lease."""
        with self.db.session() as s:
            job = s.scalar(select(Job).where(self._owned(job_id, worker)))
            if job is None:
                raise LeaseLostError(job_id)
            history = [h for h in job.history if h["iteration"] < progress.iteration]
            job.history = [*history, progress.history_entry]
            job.iteration = progress.iteration
            job.best_objective = progress.best_objective
            job.checkpoint = progress.checkpoint
            job.lease_expires_at = self.clock() + dt.timedelta(seconds=lease_s)

    def load_checkpoint(self, job_id: str) -> bytes | None:
        with self.db.session() as s:
            return s.scalar(select(Job.checkpoint).where(Job.id == job_id))

    def finish(
        self,
        job_id: str,
        worker: str,
        state: JobState,
        *,
        result: dict[str, Any] | None = None,
        gains_yaml: str | None = None,
        error: str | None = None,
    ) -> None:
        with self.db.session() as s:
            done = s.execute(
                update(Job)
                .where(self._owned(job_id, worker))
                .values(
                    state=state,
                    result=result,
                    gains_yaml=gains_yaml,
                    error=error,
                    finished_at=self.clock(),
                    lease_owner=None,
                    lease_expires_at=None,
                )
            )
            if done.rowcount != 1:  # type: ignore[attr-defined]
                raise LeaseLostError(job_id)

    def release(self, job_id: str, worker: str) -> None:
        """Give a running job back to the queue (its worker shutting down, or its Dask
        cluster unreachable); its checkpoint stays for the next claim."""
        with self.db.session() as s:
            s.execute(
                update(Job)
                .where(self._owned(job_id, worker))
                .values(state=JobState.QUEUED, lease_owner=None, lease_expires_at=None)
            )
