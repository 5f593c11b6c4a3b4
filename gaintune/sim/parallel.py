"""A run's chunks over the machine's cores: Python threads, each calling a compiled
kernel that releases the GIL on its own contiguous range of chunks.

Why not numba's `parallel=True`: its parfor passes (copy propagation and hoisting over
the fully inlined loop body, then lowering the body as a gufunc) were three quarters of
every kernel's compile time. Measured on the 2-core machine of the README's figures,
from an empty cache (CPU time of its first `simulate`): the PID joint kernel took 43.8 s
with `prange`, 12.6 s as a plain loop over chunks. The chunks of a run are independent
(each owns its rows of the blocks, `sim.lanes`), so the threads need no synchronisation
but the final join, and each thread runs the same vectorised lane loops the parfor body
ran.
"""

from __future__ import annotations

import os
import threading
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor

_threads = [max(1, int(os.environ.get("NUMBA_NUM_THREADS") or os.cpu_count() or 1))]
_pool: list[ThreadPoolExecutor] = []
_pool_lock = threading.Lock()


def kernel_threads() -> int:
    """How many threads a run's chunks are spread over (default: one per core, or
    `NUMBA_NUM_THREADS`)."""
    return _threads[0]


def set_kernel_threads(threads: int) -> None:
    """Spread the chunks of later runs over `threads` threads (1: the calling thread)."""
    if threads < 1:
        raise ValueError(f"threads: must be at least 1, not {threads}")
    _threads[0] = threads


def chunk_ranges(n_chunks: int, pieces: int) -> list[tuple[int, int]]:
    """[0, n_chunks) cut into at most `pieces` contiguous ranges of near-equal size."""
    pieces = max(1, min(pieces, n_chunks))
    bounds = [n_chunks * i // pieces for i in range(pieces + 1)]
    return [(bounds[i], bounds[i + 1]) for i in range(pieces) if bounds[i] < bounds[i + 1]]


def _shared_pool() -> ThreadPoolExecutor:
    with _pool_lock:
        if not _pool:
            _pool.append(ThreadPoolExecutor(max_workers=8, thread_name_prefix="gaintune-chunks"))
        return _pool[0]


def over_chunks(run: Callable[[int, int], None], n_chunks: int) -> None:
    """Call run(first, stop) once per range of `chunk_ranges(n_chunks, kernel_threads())`,
    the first range on the calling thread and the others on the shared pool; returns
    when all are done and re-raises the first error.

    The pool's threads only ever run such ranges, never wait on the pool themselves, so
    callers on other threads (the robustness sweeps run side by side) cannot deadlock it.
    """
    ranges = chunk_ranges(n_chunks, kernel_threads())
    if len(ranges) <= 1:
        run(0, n_chunks)
        return
    futures = [_shared_pool().submit(run, first, stop) for first, stop in ranges[1:]]
    try:
        run(*ranges[0])
    finally:
        errors = [f.exception() for f in futures]  # wait for every range, even on error
    for error in errors:
        if error is not None:
            raise error
