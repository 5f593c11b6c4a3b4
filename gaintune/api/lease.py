"""What a worker holds while it runs a job: the lease, renewed by a heartbeat thread that
also reads the job's cancel flag, and the tuner's checkpoint written under that lease."""

from __future__ import annotations

import logging
import pickle
import threading
import time
from collections.abc import Callable
from dataclasses import asdict, replace

from gaintune.api.leased_jobs import LeaseLostError, Progress
from gaintune.api.settings import Settings
from gaintune.api.store import JobStore
from gaintune.tuner.checkpoint import CheckpointError, RunState, run_state

log = logging.getLogger("gaintune.worker")
CANCEL_POLL_S = 1.0  # how often a running job's cancel flag is read (at most)


class DatabaseCheckpoint:
    """The tuner's CheckpointStore on the job row, written under the worker's lease."""

    def __init__(self, store: JobStore, job_id: str, worker: str, lease_s: float) -> None:
        self.store, self.job_id, self.worker, self.lease_s = store, job_id, worker, lease_s

    def save(self, state: RunState) -> None:
        last = state.history[-1]
        # the job's iterations count on from the stages before this one (`tuner.joints`)
        entry = asdict(replace(last, iteration=state.offset + last.iteration))
        self.store.save_progress(
            self.job_id,
            self.worker,
            self.lease_s,
            Progress(
                state.offset + state.iteration,
                float(state.best_objective),
                entry,
                pickle.dumps(state, protocol=pickle.HIGHEST_PROTOCOL),
            ),
        )

    def load(self) -> RunState | None:
        blob = self.store.load_checkpoint(self.job_id)
        if blob is None:
            return None
        try:
            loaded = pickle.loads(blob)
        except Exception as e:  # written by another version of the code
            raise CheckpointError(f"checkpoint: cannot be read ({type(e).__name__})") from e
        return run_state(loaded, f"job {self.job_id}'s checkpoint")


class Lease:
    """Renews the lease every heartbeat in a thread and reads the cancel flag every
    second (and once on entry: a job cancelled as it was claimed runs nothing). The
    lease counts as lost when another worker holds it, or when no renewal got through
    for a whole lease period (the database unreachable: someone else may hold it now).

    `clock` (seconds, monotonic) says when a heartbeat is due and how long ago the last
    renewal got through; a test gives a fake one and calls `look` itself, as the thread
    does at every poll, instead of waiting for heartbeats in real time."""

    def __init__(
        self,
        store: JobStore,
        job_id: str,
        worker: str,
        settings: Settings,
        *,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.store, self.job_id, self.worker, self.settings = store, job_id, worker, settings
        self.clock = clock
        self.cancel_requested = store.cancel_requested(job_id)
        self.lost = False
        self._renewed = clock()  # the claim took the lease
        self._next_beat = self._renewed + settings.heartbeat_seconds
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True, name="lease")

    def __enter__(self) -> Lease:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join()

    def _run(self) -> None:
        poll_s = min(self.settings.heartbeat_seconds, CANCEL_POLL_S)
        while not self._stop.wait(poll_s):
            if not self.look():
                return

    def look(self) -> bool:
        """One poll of the thread: renew the lease if a heartbeat is due, else read the
        cancel flag. False once the lease is lost (`lost` set): the thread stops."""
        heartbeat_s = self.settings.heartbeat_seconds
        try:
            if self.clock() >= self._next_beat:
                self._next_beat = self.clock() + heartbeat_s
                self.cancel_requested = self.store.heartbeat(
                    self.job_id, self.worker, self.settings.lease_seconds
                )
                self._renewed = self.clock()
            else:
                self.cancel_requested = self.store.cancel_requested(self.job_id)
        except LeaseLostError:
            self.lost = True
            return False
        except Exception:
            log.exception("heartbeat failed for job %s", self.job_id)
        if self.clock() - self._renewed > self.settings.lease_seconds:
            log.warning("job %s: no renewal for a lease period; leaving it", self.job_id)
            self.lost = True
            return False
        return True

    def should_stop(self) -> bool:
        return self.cancel_requested or self.lost
