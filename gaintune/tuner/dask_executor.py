"""The Dask executor: an iteration's chunks on a Dask cluster (`distributed`).

The chunks, their scores and the local executor are `tuner.executor`'s; this module holds
only the cluster's side: the client, the retries when the scheduler goes away, the
interrupt while chunks are out, and the worker plugin that sets up each worker's kernel
cache.
"""

from __future__ import annotations

import contextlib
import logging
import pickle
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import KW_ONLY, dataclass, field
from typing import Any

import numpy as np

from gaintune.sim.controllers import CONTROLLERS
from gaintune.sim.errors import InputError
from gaintune.sim.objective import ObjectiveWeights
from gaintune.sim.scenario import Scenario
from gaintune.tuner.constraints import Constraint
from gaintune.tuner.executor import (
    DEFAULT_CHUNK_STEPS,
    INTERRUPT_POLL_S,
    Chunk,
    ExecutorError,
    Interrupt,
    IterationInterruptedError,
    ScenarioScore,
    Work,
    assemble,
    plan_chunks,
    score_chunk,
)
from gaintune.tuner.survival import Survival

log = logging.getLogger("gaintune.executor")  # the executor's logger, as before the split


@dataclass
class ChunkStats:
    """What the last iteration moved: chunks, bytes out and back (pickled), seconds."""

    chunks: int = 0
    bytes_sent: int = 0
    bytes_received: int = 0
    seconds: float = 0.0


@dataclass
class DaskExecutor:
    """Chunks on a Dask cluster (`distributed`); this process is the Dask client.

    A chunk carries its scenarios (about 1.6 kB each, pickled) and its gains slice, and
    returns its scores: nothing lives only on a worker, so a worker lost mid-iteration
    costs only its chunks, which Dask runs elsewhere. The scheduler lost: the iteration is
    retried `retries` times with a doubling backoff (a new connection each time), then
    ExecutorError. `sleep` waits out a backoff (a test records the waits instead)."""

    scheduler: str
    _: KW_ONLY
    chunk_steps: int = DEFAULT_CHUNK_STEPS
    retries: int = 3
    backoff_s: float = 1.0
    connect_timeout_s: float = 10.0
    sleep: Callable[[float], None] = field(default=time.sleep, repr=False, compare=False)
    stats: ChunkStats = field(default_factory=ChunkStats)
    _client: Any = None

    def client(self) -> Any:
        if self._client is None:
            from distributed import Client

            self._client = Client(
                self.scheduler, timeout=self.connect_timeout_s, set_as_default=False
            )
            self._client.register_plugin(kernel_cache_plugin(), name="gaintune-kernel-cache")
        return self._client

    def score(self, work: Work, interrupt: Interrupt | None = None) -> list[ScenarioScore]:
        controller = work.controller
        name = controller if isinstance(controller, str) else controller.name
        if CONTROLLERS.get(name) is None or (
            not isinstance(controller, str) and CONTROLLERS[name] is not controller
        ):
            raise InputError(
                f"executor: {name!r} is not a registered controller; a Dask worker can "
                "only run the controllers it has installed"
            )
        chunks = plan_chunks(work, self.chunk_steps)
        last: Exception | None = None
        for attempt in range(self.retries + 1):
            if attempt:
                wait = self.backoff_s * 2 ** (attempt - 1)
                log.warning(
                    "dask scheduler %s: %s; retry %d of %d in %.1f s",
                    self.scheduler,
                    last,
                    attempt,
                    self.retries,
                    wait,
                )
                self.sleep(wait)
            try:
                return self._score(work, name, chunks, interrupt)
            except Exception as e:
                if type(e).__name__ == "KilledWorker":  # not the scheduler: a chunk's fault
                    raise ExecutorError(
                        f"executor: a chunk's workers kept dying on {self.scheduler} ({e}); "
                        "see the Dask workers' logs (memory?)"
                    ) from e
                if not lost_connection(e):
                    raise  # the simulation's own error, raised on the worker: not the cluster
                last = e
                self._drop_client()
        raise ExecutorError(
            f"executor: the Dask scheduler at {self.scheduler} is unreachable after "
            f"{self.retries + 1} attempts ({type(last).__name__}: {last})"
        )

    def _score(
        self, work: Work, controller: str, chunks: Sequence[Chunk], interrupt: Interrupt | None
    ) -> list[ScenarioScore]:
        client = self.client()
        start = time.perf_counter()
        futures, sent = [], 0
        for c in chunks:
            gains = work.gains[c.start : c.stop]
            scenarios = [work.scenarios[i] for i in c.scenarios]
            sent += len(pickle.dumps((scenarios, gains)))
            futures.append(
                client.submit(
                    _score_remote,
                    controller,
                    scenarios,
                    gains,
                    weights=work.weights,
                    constraints=work.constraints,
                    survival=work.survival,
                    pure=False,
                )
            )
        if interrupt is not None:
            self._wait(client, futures, interrupt)
        outcomes = client.gather(futures)
        self.stats = ChunkStats(
            len(chunks),
            sent,
            sum(len(pickle.dumps(o)) for o in outcomes),
            time.perf_counter() - start,
        )
        return assemble(work, chunks, outcomes)

    def _wait(self, client: Any, futures: list[Any], interrupt: Interrupt) -> None:
        """Until every chunk is back, asking `interrupt` whenever one comes back (and at
        least every INTERRUPT_POLL_S): True cancels the chunks still pending (Dask stops
        those not started) and abandons the iteration."""
        returned = threading.Event()
        for future in futures:
            future.add_done_callback(lambda _: returned.set())
        while True:
            returned.clear()
            pending = sum(not f.done() for f in futures)
            if not pending:
                return
            if interrupt():
                client.cancel(futures)
                raise IterationInterruptedError(f"{pending} of {len(futures)} chunks cancelled")
            returned.wait(INTERRUPT_POLL_S)

    def _drop_client(self) -> None:
        client, self._client = self._client, None
        if client is not None:
            with contextlib.suppress(Exception):  # already broken: nothing left to close
                client.close(timeout=1)

    def close(self) -> None:
        self._drop_client()


def lost_connection(error: Exception) -> bool:
    """A connection to the cluster failed (refused, timed out, closed by distributed)."""
    package = type(error).__module__.split(".")[0]
    return isinstance(error, OSError | TimeoutError) or package in ("distributed", "tornado")


def _score_remote(
    controller: str,
    scenarios: list[Scenario],
    gains: np.ndarray,
    *,
    weights: ObjectiveWeights,
    constraints: tuple[Constraint, ...],
    survival: Survival,
) -> list[ScenarioScore]:
    return score_chunk(
        controller, scenarios, gains, weights=weights, constraints=constraints, survival=survival
    )


def kernel_cache_plugin() -> Any:
    """A Dask worker plugin: on each worker, the kernel cache folder of that machine,
    chosen once, and one BLAS thread (`sim.runtime.configure_process`); each worker
    process then compiles or loads a controller's kernel once (`sim.runner.kernel_for`)
    for every later chunk."""
    from distributed import WorkerPlugin

    class KernelCache(WorkerPlugin):
        idempotent = True

        def setup(self, worker: Any) -> None:
            from gaintune.sim.runtime import configure_process

            configure_process()

    return KernelCache()
