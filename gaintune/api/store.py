"""The job queue in the database: submit, claim with a lease, heartbeat, checkpoint, finish.

Every write a worker makes is guarded by its lease (`lease_owner = me AND state =
running`): a worker whose lease was taken over can no longer touch the job, so a job is
never finished twice or by a worker that was presumed dead. Claims are atomic: a
candidate is picked (PostgreSQL: `FOR UPDATE SKIP LOCKED`) and taken by a conditional
UPDATE whose row count says whether this worker won it. A cancel is final: a job whose
cancel was requested is never claimed again, so a worker lost after the request (or one
that gave the job back meanwhile) cannot make it run another iteration.
"""

from __future__ import annotations

import datetime as dt
import hashlib
import json
import uuid
from collections.abc import Callable, Sequence
from typing import Any

from sqlalchemy import delete, func, select, update
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session, defer

from gaintune.api.db import Database, StorageError
from gaintune.api.ids import ID_TEXT, MIN_ID_PREFIX
from gaintune.api.leased_jobs import LeasedJobs
from gaintune.api.models import Job, JobState, Robot, utcnow
from gaintune.sim.errors import InputError


class JobNotFoundError(LookupError):
    """No job with that id (HTTP 404)."""


class AmbiguousJobIdError(LookupError):
    """A job id prefix that more than one job's id starts with (HTTP 400)."""


class JobStateError(RuntimeError):
    """The job is not in a state that allows the operation (HTTP 409)."""


class IdempotencyConflictError(RuntimeError):
    """An Idempotency-Key already used with another request (HTTP 409)."""


class QuotaExceededError(RuntimeError):
    """The client has its quota of queued or running jobs (HTTP 429)."""


FINISHED = [state for state in JobState if state.is_finished()]


def request_digest(request: dict[str, Any]) -> str:
    """sha256 of the request's canonical JSON: equal requests, equal digests."""
    canonical = json.dumps(request, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(canonical.encode()).hexdigest()


class JobStore(LeasedJobs):
    """The job queue; its worker side (claim, and the writes under a lease) is `LeasedJobs`.
    `clock` gives the time leases and job stamps are read against (naive UTC): a test
    advances a fake one instead of sleeping past a lease."""

    def __init__(self, db: Database, clock: Callable[[], dt.datetime] = utcnow) -> None:
        self.db, self.clock = db, clock

    # -- the API side -------------------------------------------------------------------

    def create(
        self,
        request: dict[str, Any],
        controller: str,
        optimizer: str,
        total_iterations: int,
        *,
        idempotency_key: str | None = None,
        client: str | None = None,
        particles: int | None = None,
        quota: int | None = None,
        robot_id: str | None = None,
    ) -> tuple[Job, bool]:
        """Store a queued job; returns (job, created). With an idempotency key already
        stored for the same request, that job instead (created False); for another
        request, IdempotencyConflictError. The unique index on the key decides: an insert
        of a stored key fails, and the stored job is read instead, so racing submissions
        of one key store one job. With a `quota`, a client with that many queued or
        running jobs gets QuotaExceededError: counted and inserted in one transaction
        under the client's lock, so concurrent submissions cannot all pass the count.
        With a `robot_id`, the uploaded robot must still be there (under its lock, which
        `RobotStore.delete` takes too): InputError if it was deleted meanwhile."""
        digest = request_digest(request)
        job = Job(
            id=str(uuid.uuid4()),
            state=JobState.QUEUED,
            controller=controller,
            optimizer=optimizer,
            request=request,
            created_at=self.clock(),
            attempts=0,
            cancel_requested=False,
            iteration=0,
            total_iterations=total_iterations,
            particles=particles,
            history=[],
            idempotency_key=idempotency_key,
            request_sha256=digest,
            client=client,
        )
        try:
            with self.db.session() as s:
                stored = self._admit(s, job, quota=quota, robot_id=robot_id)
                if stored is not None:
                    return stored, False
                s.add(job)
        except StorageError as e:
            if idempotency_key is None or not isinstance(e.__cause__, IntegrityError):
                raise
            winner = self._by_key(idempotency_key, digest)
            if winner is None:
                raise
            return winner, False
        return job, True

    def _admit(
        self, s: Session, job: Job, *, quota: int | None, robot_id: str | None
    ) -> Job | None:
        """The checks `create` makes in its transaction before it adds `job`: the job
        already stored under its idempotency key (returned), the client's quota, the
        uploaded robot still there."""
        client, key = job.client, job.idempotency_key
        if quota is not None and client is not None:
            self.db.lock(s, f"quota:{client}")
            if key is not None and (
                stored := s.scalar(select(Job).where(Job.idempotency_key == key))
            ):
                if stored.request_sha256 != job.request_sha256:
                    raise IdempotencyConflictError(
                        f"Idempotency-Key: {key!r} was used for another request (job {stored.id})"
                    )
                return stored
            if self._active(s, client) >= quota:
                raise QuotaExceededError(
                    f"quota: {quota} queued or running jobs for this client; "
                    "wait for one to finish or cancel one"
                )
        if robot_id is not None:
            self.db.lock(s, f"robot:{robot_id}")
            if s.get(Robot, robot_id) is None:
                raise InputError(f"robot: robot {robot_id} was deleted; see GET /robots")
        return None

    def replay(self, key: str, request: dict[str, Any]) -> Job | None:
        """The job an Idempotency-Key created for this request, if any (a conflict for
        another request raises IdempotencyConflictError)."""
        return self._by_key(key, request_digest(request))

    def _by_key(self, key: str, digest: str) -> Job | None:
        with self.db.session() as s:
            job = s.scalar(select(Job).where(Job.idempotency_key == key))
        if job is not None and job.request_sha256 != digest:
            raise IdempotencyConflictError(
                f"Idempotency-Key: {key!r} was used for another request (job {job.id})"
            )
        return job

    def resolve(self, job_id: str) -> str:
        """The full id of the job that `job_id` names: its id, or a prefix of it that no
        other job's id starts with (`gaintune jobs` prints ids; users copy their start).
        Raises InputError for a prefix shorter than MIN_ID_PREFIX, JobNotFoundError when
        no id starts with it, AmbiguousJobIdError when several do."""
        prefix = job_id.lower()
        if ID_TEXT.fullmatch(prefix) is None:
            raise JobNotFoundError(f"job {job_id} not found")
        if len(prefix) < MIN_ID_PREFIX:
            raise InputError(
                f"job_id: {job_id!r} is too short; give the id or at least its first "
                f"{MIN_ID_PREFIX} characters"
            )
        with self.db.session() as s:
            # a full id is a prefix of itself only: uuids all have the same length
            matches = s.scalars(
                select(Job.id).where(Job.id.startswith(prefix, autoescape=True)).limit(3)
            ).all()
        if not matches:
            raise JobNotFoundError(f"job {job_id} not found")
        if len(matches) > 1:
            shown = ", ".join(matches[:2]) + (", ..." if len(matches) > 2 else "")
            raise AmbiguousJobIdError(
                f"job_id: {job_id!r} is ambiguous, the ids of several jobs start with it "
                f"({shown}); give more characters"
            )
        return matches[0]

    def get(self, job_id: str) -> Job:
        return self.db.get(Job, job_id, JobNotFoundError(f"job {job_id} not found"))

    def list(
        self, state: JobState | None = None, offset: int = 0, limit: int = 50
    ) -> tuple[Sequence[Job], int]:
        with self.db.session() as s:
            # a list shows no checkpoint, history or result: leave them in the database
            query = select(Job).options(
                defer(Job.checkpoint), defer(Job.history), defer(Job.result), defer(Job.gains_yaml)
            )
            counter = select(func.count()).select_from(Job)
            if state is not None:
                query = query.where(Job.state == state)
                counter = counter.where(Job.state == state)
            jobs = s.scalars(
                query.order_by(Job.created_at.desc(), Job.id).offset(offset).limit(limit)
            ).all()
            return jobs, int(s.scalar(counter) or 0)

    def counts(self) -> dict[str, int]:
        """Jobs per state, every state listed."""
        with self.db.session() as s:
            rows = s.execute(select(Job.state, func.count()).group_by(Job.state)).all()
        found = {str(state): int(count) for state, count in rows}
        return {state.value: found.get(state.value, 0) for state in JobState}

    def cancel(self, job_id: str) -> Job:
        """Queued: cancelled now. Running: the worker stops within a chunk of its
        iteration, or, lost meanwhile, the next claim marks the job cancelled."""
        with self.db.session() as s:
            state = s.scalar(select(Job.state).where(Job.id == job_id))
            if state is None:
                raise JobNotFoundError(f"job {job_id} not found")
            if JobState(state).is_finished():
                raise JobStateError(f"job {job_id} is already {state}")
            dropped = s.execute(
                update(Job)
                .where(Job.id == job_id, Job.state == JobState.QUEUED)
                .values(state=JobState.CANCELLED, finished_at=self.clock())
            )
            if dropped.rowcount == 0:  # type: ignore[attr-defined]  # claimed meanwhile
                s.execute(update(Job).where(Job.id == job_id).values(cancel_requested=True))
        return self.get(job_id)

    def active_count(self, client: str) -> int:
        """Queued or running jobs a client submitted."""
        with self.db.session() as s:
            return self._active(s, client)

    @staticmethod
    def _active(s: Session, client: str) -> int:
        count = s.scalar(
            select(func.count())
            .select_from(Job)
            .where(Job.client == client, Job.state.in_([JobState.QUEUED, JobState.RUNNING]))
        )
        return int(count or 0)

    def timings(self) -> tuple[Sequence[float], Sequence[float]]:
        """Seconds from submission to first claim of every started job, and seconds per
        iteration of every finished job that ran (for the metrics)."""
        with self.db.session() as s:
            rows = s.execute(
                select(Job.created_at, Job.started_at, Job.finished_at, Job.iteration).where(
                    Job.started_at.is_not(None)
                )
            ).all()
        waits, per_iteration = [], []
        for created, started, finished, iterations in rows:
            if started is None:
                continue
            waits.append((started - created).total_seconds())
            if finished is not None and iterations > 0:
                per_iteration.append((finished - started).total_seconds() / iterations)
        return waits, per_iteration

    def delete(self, job_id: str) -> None:
        """Remove a finished job and everything stored with it; a queued or running job
        must be cancelled first (JobStateError)."""
        with self.db.session() as s:
            state = s.scalar(select(Job.state).where(Job.id == job_id))
            if state is None:
                raise JobNotFoundError(f"job {job_id} not found")
            if not JobState(state).is_finished():
                raise JobStateError(f"job {job_id} is {state}: cancel it before deleting it")
            s.execute(delete(Job).where(Job.id == job_id, Job.state.in_(FINISHED)))

    def prune(self, older_than: dt.timedelta) -> int:
        """Delete the jobs that finished more than `older_than` ago; returns how many."""
        cutoff = self.clock() - older_than
        with self.db.session() as s:
            removed = s.execute(
                delete(Job).where(Job.state.in_(FINISHED), Job.finished_at < cutoff)
            )
            return int(removed.rowcount)  # type: ignore[attr-defined]
