"""Worker processes: claim a job, run the tuning loop under a lease, checkpoint, finish.

A heartbeat thread renews the lease while the simulation runs (the kernels release the
GIL) and reads the job's cancel flag every second; the loop checkpoints into the database
after every iteration, so a job whose worker died is taken over by another worker and
resumed from its last iteration, with the same result as if it had never stopped.

A cancel, the attempt's deadline (GAINTUNE_MAX_JOB_SECONDS), the worker's shutdown and a
lost lease are looked at between the chunks of an iteration, so each stops the work
within a chunk however large the iteration: the iteration in progress is abandoned (not
checkpointed) and the job ends with the best of the iterations before it.
"""

from __future__ import annotations

import faulthandler
import logging
import os
import socket
import sys
import threading
import time
import traceback
import uuid
from collections.abc import Callable
from dataclasses import asdict, dataclass, replace
from typing import Any

from gaintune.api.db import Database
from gaintune.api.lease import DatabaseCheckpoint, Lease
from gaintune.api.leased_jobs import LeaseLostError
from gaintune.api.models import Job, JobState
from gaintune.api.robots import RobotStore
from gaintune.api.schemas import JobCreate, JobResult
from gaintune.api.settings import Settings
from gaintune.api.specs import build_spec
from gaintune.api.store import JobStore
from gaintune.sim.compiling import Compile, on_compile
from gaintune.sim.errors import InputError
from gaintune.tuner.best_gains import best_gain_document, dump_yaml
from gaintune.tuner.checkpoint import CheckpointError
from gaintune.tuner.executor import ExecutorError
from gaintune.tuner.results import TuneResult
from gaintune.tuner.spec import TuneSpec
from gaintune.tuner.tuning import NothingTunedError, run_tuning

log = logging.getLogger("gaintune.worker")


def result_payload(result: TuneResult) -> dict[str, Any]:
    """The job row's `result`: a `JobResult`, stored as JSON."""
    return JobResult(
        best_gains=result.best_gains,
        best_objective=result.best_objective,
        scenarios=result.scenario_metrics,
        pareto_front=result.pareto,
        iterations_done=result.iterations_done,
        stopped_early=result.stopped_early,
        constraints=None if result.constraints is None else asdict(result.constraints),
        validation=None if result.validation is None else asdict(result.validation),
        robustness=result.robustness,
    ).model_dump(mode="json")


@dataclass(frozen=True)
class _Attempt:
    """How an attempt under the lease ended: its result (None if no iteration finished),
    whether the job was cancelled, and whether it ran past GAINTUNE_MAX_JOB_SECONDS."""

    result: TuneResult | None
    cancelled: bool
    capped: bool


class Worker:
    def __init__(
        self,
        settings: Settings,
        worker_id: str | None = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        """`clock` (seconds, monotonic) times an attempt against GAINTUNE_MAX_JOB_SECONDS
        and its lease's heartbeats (`Lease`): a test gives a fake one."""
        self.settings = settings
        self.clock = clock
        self.db = Database(settings.database_url)
        self.store = JobStore(self.db)
        self.robots = RobotStore(self.db, settings.robots_dir)
        self.id = worker_id or f"{socket.gethostname()}:{os.getpid()}:{uuid.uuid4().hex[:8]}"
        self.stopping = threading.Event()

    def run_forever(self, stop: threading.Event) -> None:
        self.stopping = stop
        log.info("worker %s polling %s", self.id, self.settings.database_url)
        while not stop.is_set():
            try:
                worked = self.run_one()
            except Exception:
                log.exception("worker %s: unexpected error", self.id)
                worked = False
            if not worked:
                stop.wait(self.settings.poll_seconds)
        log.info("worker %s: stopped", self.id)

    def run_one(self) -> bool:
        """Claim and run one job; False if the queue was empty."""
        job = self.store.claim(self.id, self.settings.lease_seconds, self.settings.max_attempts)
        if job is None:
            return False
        log.info(
            "worker %s: job %s (attempt %d)",
            self.id,
            job.id,
            job.attempts,
            extra={"job_id": job.id, "worker": self.id},
        )
        self.process(job)
        return True

    def process(self, job: Job) -> None:
        """Run a claimed job in three stages: its spec, an attempt under its lease, the
        ending that attempt calls for (finished, failed, cancelled or given back)."""
        spec = self._spec(job)
        if spec is None:
            return
        attempt = self._attempt(job, spec)
        if attempt is not None:
            self._conclude(job, spec, attempt)

    def _spec(self, job: Job) -> TuneSpec | None:
        """The job's TuneSpec on this worker's executor; None (and the job failed) if its
        request no longer describes one."""
        try:
            spec = build_spec(
                JobCreate.model_validate(job.request), self.settings.studies_dir, self.robots
            )
        except InputError as e:  # validated at submit, but the study file may have changed
            self._finish(job, JobState.FAILED, error=str(e))
            return None
        if self.settings.dask_scheduler:
            # this process becomes the Dask client; the results are the local ones
            executor = self.settings.dask_executor(
                self.settings.dask_scheduler, spec.executor.chunk_steps
            )
            spec = replace(spec, executor=executor)
        return spec

    def _attempt(self, job: Job, spec: TuneSpec) -> _Attempt | None:
        """Tune under the job's lease; None when the job is already dealt with (failed,
        back to the queue, or its lease lost)."""
        checkpoint = DatabaseCheckpoint(self.store, job.id, self.id, self.settings.lease_seconds)
        started = self.clock()
        capped = threading.Event()  # this attempt ran past GAINTUNE_MAX_JOB_SECONDS
        try:
            with Lease(self.store, job.id, self.id, self.settings, clock=self.clock) as lease:

                def should_stop() -> bool:
                    if self.clock() - started > self.settings.max_job_seconds:
                        capped.set()
                    return lease.should_stop() or self.stopping.is_set() or capped.is_set()

                result: TuneResult | None = self._tune(job, spec, checkpoint, should_stop)
        except NothingTunedError:  # stopped in its first iteration: no best gains to keep
            result = None
        except LeaseLostError:
            log.warning(
                "worker %s: lost the lease of job %s; leaving it",
                self.id,
                job.id,
                extra={"job_id": job.id, "worker": self.id},
            )
            return None
        except ExecutorError as e:
            self._cluster_lost(job, e)
            return None
        except Exception as e:
            detail = "".join(traceback.format_exception_only(type(e), e)).strip()
            self._finish(job, JobState.FAILED, error=f"tuning failed: {detail}")
            return None
        if lease.lost:
            return None
        return _Attempt(result, cancelled=lease.cancel_requested, capped=capped.is_set())

    def _tune(
        self,
        job: Job,
        spec: TuneSpec,
        checkpoint: DatabaseCheckpoint,
        should_stop: Callable[[], bool],
    ) -> TuneResult:
        """Resume from the job's checkpoint, or start over if it cannot be read."""

        def on_phase(what: str) -> None:
            log.info(
                "job %s: %s",
                job.id,
                what,
                extra={"job_id": job.id, "worker": self.id},
            )

        def tune(resume: bool) -> TuneResult:
            with on_compile(self._compile_phase(job)):
                return run_tuning(
                    spec,
                    checkpoint,
                    resume=resume,
                    should_stop=should_stop,
                    on_phase=on_phase,
                    interrupt=should_stop,
                )

        try:
            return tune(resume=True)
        except CheckpointError as e:
            # e.g. the service was upgraded while the job ran: it cannot continue
            # exactly, so it starts again rather than fail (its request is intact)
            log.warning(
                "worker %s: job %s starts over: %s",
                self.id,
                job.id,
                e,
                extra={"job_id": job.id, "worker": self.id},
            )
            return tune(resume=False)

    def _conclude(self, job: Job, spec: TuneSpec, attempt: _Attempt) -> None:
        """Finish the job as its attempt ended, or give it back to the queue when the
        worker is shutting down."""
        result = attempt.result
        stopped = result is None or result.stopped_early
        error = None
        if stopped and attempt.capped and not attempt.cancelled:
            done = 0 if result is None else len(result.history)
            kept = "no iteration finished" if result is None else "the best gains so far are kept"
            error = (
                f"wall-clock cap GAINTUNE_MAX_JOB_SECONDS = {self.settings.max_job_seconds:g} s "
                f"reached after {done} of {spec.total_iterations} iterations; {kept}"
            )
        elif stopped and not attempt.cancelled:  # shutting down
            self.store.release(job.id, self.id)
            log.info(
                "worker %s: shutting down; job %s back to the queue, to resume after "
                "iteration %d (its checkpoint)",
                self.id,
                job.id,
                self.store.get(job.id).iteration,
                extra={"job_id": job.id, "worker": self.id},
            )
            return
        state = JobState.CANCELLED if attempt.cancelled else JobState.SUCCEEDED
        state = JobState.FAILED if error else state
        if result is None:
            self._finish(job, state, error=error)
            return
        document = best_gain_document(result, job.request.get("study"))
        document["provenance"]["job"] = job.id
        self._finish(
            job,
            state,
            result=result_payload(result),
            gains_yaml=dump_yaml(document),
            error=error,
        )

    def _compile_phase(self, job: Job) -> Callable[[Compile], None]:
        """Shows a kernel compile as the job's phase (the dashboard, `GET /jobs/{id}`) and
        logs it: a cold job would otherwise sit at 0 % with no word for minutes."""

        def show(event: Compile) -> None:
            phase = event.announcement if event.took_s is None else None
            extra = {"job_id": job.id, "worker": self.id}
            if phase is not None:
                log.info("job %s: %s", job.id, phase, extra=extra)
            else:
                log.info(
                    "job %s: compiled the %s kernel in %.1f s",
                    job.id,
                    event.kernel,
                    event.took_s,
                    extra=extra,
                )
            try:
                self.store.set_phase(job.id, self.id, phase)
            except Exception as e:  # the phase is a courtesy: never fail the job for it
                log.warning("job %s: phase not stored: %s", job.id, e, extra=extra)

        return show

    def _cluster_lost(self, job: Job, error: ExecutorError) -> None:
        """The cluster could not run an iteration: back to the queue, whose next claim
        resumes from the checkpoint, until the job's attempts are spent."""
        if job.attempts < self.settings.max_attempts:
            log.warning(
                "worker %s: job %s back to the queue (attempt %d of %d): %s",
                self.id,
                job.id,
                job.attempts,
                self.settings.max_attempts,
                error,
                extra={"job_id": job.id, "worker": self.id},
            )
            self.store.release(job.id, self.id)
            return
        self._finish(
            job,
            JobState.FAILED,
            error=f"{error}; giving up after {job.attempts} attempts",
        )

    def _finish(self, job: Job, state: JobState, **fields: Any) -> None:
        try:
            self.store.finish(job.id, self.id, state, **fields)
            log.info(
                "worker %s: job %s %s",
                self.id,
                job.id,
                state,
                extra={"job_id": job.id, "worker": self.id},
            )
        except LeaseLostError:
            log.warning(
                "worker %s: job %s was taken over before it finished",
                self.id,
                job.id,
                extra={"job_id": job.id, "worker": self.id},
            )


def watch_supervisor(stop: threading.Event, orphan_seconds: float) -> None:
    """Under `gaintune serve`: stop when the serving process is gone, even if SIGKILLed.

    On Linux the kernel sends SIGTERM the moment the parent dies (PR_SET_PDEATHSIG), and
    a thread polls getppid every second everywhere (also for a parent that died before
    the signal was asked for). `stop` is looked at between the chunks of an iteration,
    so the worker gives its job back and exits within a chunk, not after its iteration.
    Should it still run `orphan_seconds` after, faulthandler's watchdog (a C thread: it
    fires whatever holds the GIL) writes every thread's stack to stderr, the service's
    log, and exits: an orphan never lingers, and the log says where it was stuck.
    """
    supervisor = os.environ.get("GAINTUNE_SUPERVISOR_PID")
    if not supervisor:
        return
    if sys.platform.startswith("linux"):
        import ctypes
        import signal

        pr_set_pdeathsig = 1
        ctypes.CDLL(None, use_errno=True).prctl(pr_set_pdeathsig, signal.SIGTERM)

    def orphaned() -> bool:
        return os.getppid() != int(supervisor)

    def leave() -> None:
        # the watchdog first: the exit must not wait on anything, a log write included
        faulthandler.dump_traceback_later(orphan_seconds, exit=True)
        stop.set()
        log.warning("the serving process %s is gone; stopping", supervisor)

    def watch() -> None:
        while not stop.wait(1.0):
            if orphaned():
                break
        if orphaned():  # also when PR_SET_PDEATHSIG's SIGTERM set `stop` first
            leave()

    if orphaned():
        leave()
        return
    threading.Thread(target=watch, daemon=True, name="supervisor-watch").start()


def run_worker(settings: Settings) -> None:
    """Entry point of `gaintune worker`: poll until SIGTERM or SIGINT."""
    import signal

    from gaintune.api.db import upgrade_schema
    from gaintune.sim.runtime import configure_process

    configure_process()
    if settings.worker_nice:
        os.nice(settings.worker_nice)  # tuning yields the CPU to the API
    upgrade_schema(settings.database_url)
    stop = threading.Event()
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: stop.set())
    # `kill -USR1 PID`: every thread's stack to the log, from a C handler (it answers
    # even where a thread holds the GIL), the worker running on
    faulthandler.register(signal.SIGUSR1, all_threads=True)
    watch_supervisor(stop, settings.orphan_seconds)
    worker = Worker(settings)
    try:
        worker.run_forever(stop)
    finally:
        worker.db.dispose()
