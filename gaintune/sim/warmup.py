"""Compile the kernels before they are needed, one process per kernel, every core busy.

Numba compiles one function at a time under a process-wide lock, so a program that needs
four controllers' kernels compiles them one after the other on one core. `warm_up` gives
each kernel a process of its own: each runs the smallest simulation that calls that
kernel (so the entry is exactly the one later runs load, `sim.cache`) and reports what
it compiled. Used by `gaintune warmup`, the Dockerfile at build time and CI.
"""

from __future__ import annotations

import multiprocessing
import os
from collections.abc import Iterable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from gaintune.sim.cache import kernel_cache_root
from gaintune.sim.compiling import TYPICAL_COMPILE_S, Compile, log, on_compile

KINDS = ("joint", "arm")  # the joint kernel; arm mode's start and control kernels


@dataclass(frozen=True)
class Built:
    """What one process did for one kernel: what it compiled, and how long that took."""

    controller: str
    kind: str
    compiled: tuple[tuple[str, float], ...]  # (kernel, seconds); empty: all from the cache
    seconds: float  # the whole task, the process's start included


def build(controller: str, kind: str, cache_root: str | None = None) -> Built:
    """Compile (or load) one controller's kernels of one kind in this process."""
    import time

    from gaintune.sim.runner import simulate
    from gaintune.sim.runtime import configure_process
    from gaintune.sim.scenario import Scenario

    started = time.perf_counter()
    configure_process(Path(cache_root) if cache_root else None)
    compiled: list[tuple[str, float]] = []

    def record(event: Compile) -> None:
        if event.took_s is not None:
            compiled.append((event.kernel, event.took_s))

    scenario = (
        Scenario(duration_s=0.002)
        if kind == "joint"
        else Scenario(duration_s=0.002, robot="ur5", mode="arm", joint="elbow_joint")
    )
    with on_compile(record):
        simulate(scenario, controller, None)
    return Built(controller, kind, tuple(compiled), time.perf_counter() - started)


def warm_up(
    controllers: Sequence[str],
    kinds: Iterable[str] = ("joint",),
    processes: int | None = None,
    cache_root: Path | None = None,
) -> list[Built]:
    """Every (controller, kind) kernel built in its own process, `processes` at a time
    (default: one per core); in the order asked."""
    return _build_all(
        [(name, kind) for kind in kinds for name in controllers], processes, cache_root
    )


def is_cached(kernel: Any) -> bool:
    """Whether a kernel dispatcher's cache folder holds an index for it (numba's cache
    object is private API: without it, say no, and the kernel compiles where it runs)."""
    index = getattr(
        getattr(getattr(kernel, "_cache", None), "_cache_file", None), "_index_path", ""
    )
    return bool(index) and Path(index).exists()


def kernels_of(controller: str, kind: str) -> tuple[Any, ...]:
    """The dispatchers a (controller, kind) task builds (decorated, not compiled)."""
    from gaintune.sim.arm import arm_kernels
    from gaintune.sim.controllers import get_controller
    from gaintune.sim.runner import kernel_for

    spec = get_controller(controller)
    return (kernel_for(spec),) if kind == "joint" else arm_kernels(spec)


def build_missing(
    controllers: Sequence[str], kinds: Iterable[str], processes: int | None = None
) -> list[Built]:
    """Build in parallel the kernels of these controllers and kinds that are not in the
    cache yet, when there are at least two to build and two cores to build them on: a
    first `gaintune batch` of four controllers then waits for the slowest kernel
    instead of the sum. Fewer compile where they are used, as before."""
    missing: dict[tuple[str, str], int] = {}  # task -> its kernels (arm mode has two)
    for kind in dict.fromkeys(kinds):
        for name in dict.fromkeys(controllers):
            kernels = kernels_of(name, kind)
            if not all(is_cached(k) for k in kernels):
                missing[name, kind] = len(kernels)
    tasks = list(missing)
    workers = min(processes or os.cpu_count() or 1, len(tasks))
    if workers < 2:
        return []
    typical = typical_seconds(tasks, workers)
    log.info(
        "compiling %d kernels in %d processes (first run of this code on this machine, "
        "about %.0f s)...",
        sum(missing.values()),
        workers,
        typical,
    )
    built = _build_all(tasks, workers, kernel_cache_root())
    for kernel, seconds in (pair for b in built for pair in b.compiled):
        log.info("compiled the %s kernel in %.1f s", kernel, seconds)
    return built


def typical_seconds(tasks: Sequence[tuple[str, str]], workers: int) -> float:
    """About how long `workers` processes take to build these (controller, kind) tasks:
    rounds of the slowest kind's typical compile time (`sim.compiling`)."""
    per_kind = {
        "joint": TYPICAL_COMPILE_S["joint"],
        "arm": TYPICAL_COMPILE_S["arm start"] + TYPICAL_COMPILE_S["arm control"],
    }
    rounds = -(-len(tasks) // max(1, workers))
    return max(per_kind[kind] for _, kind in tasks) * rounds


def _build_all(
    tasks: list[tuple[str, str]], processes: int | None, cache_root: Path | None
) -> list[Built]:
    workers = max(1, min(processes or os.cpu_count() or 1, len(tasks)))
    root = str(cache_root) if cache_root else None
    # spawn, not fork: a forked child would inherit this process's numba state and locks
    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=workers, mp_context=context) as pool:
        futures = [pool.submit(build, name, kind, root) for name, kind in tasks]
        return [future.result() for future in futures]
