"""What a worker holds while it runs a job: the lease, renewed by a heartbeat thread that
also reads the job's cancel flag, and the tuner's checkpoint written under that lease."""

from __future__ import annotations

import logging
import pickle
import threading
import time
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
    for a whole lease period (the database unreachable: someone else may hold it now)."""

    def __init__(self, store: JobStore, job_id: str, worker: str, settings: Settings) -> None:
        self.store, self.job_id, self.worker, self.settings = store, job_id, worker, settings
        self.cancel_requested = store.cancel_requested(job_id)
        self.lost = False
        self._renewed = time.monotonic()  # the claim took the lease
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True, name="lease")

    def __enter__(self) -> Lease:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join()

    def _run(self) -> None:
        heartbeat_s = self.settings.heartbeat_seconds
        next_beat = time.monotonic() + heartbeat_s
        while not self._stop.wait(min(heartbeat_s, CANCEL_POLL_S)):
            try:
                if time.monotonic() >= next_beat:
                    next_beat = time.monotonic() + heartbeat_s
                    self.cancel_requested = self.store.heartbeat(
                        self.job_id, self.worker, self.settings.lease_seconds
                    )
                    self._renewed = time.monotonic()
                else:
                    self.cancel_requested = self.store.cancel_requested(self.job_id)
            except LeaseLostError:
                self.lost = True
                return
            except Exception:
                log.exception("heartbeat failed for job %s", self.job_id)
            if time.monotonic() - self._renewed > self.settings.lease_seconds:
                log.warning("job %s: no renewal for a lease period; leaving it", self.job_id)
                self.lost = True
                return

    def should_stop(self) -> bool:
        return self.cancel_requested or self.lost
