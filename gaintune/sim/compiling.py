"""Compiling the kernels, and saying so: which kernel, about how long, how long it took.

Numba emits a "numba:compile" event around every compilation it does and none around a
load from the cache, so a listener sees exactly the compiles that cost time. The
simulator does no I/O of its own: it logs on the `gaintune.kernels` logger (the command
line prints it on stderr, a worker in its log) and calls the functions registered with
`on_compile` (a service worker shows its job's phase as "compiling").
"""

from __future__ import annotations

import logging
import threading
import time
import types
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

import numba as nb
import numba.core.event as numba_event

KERNEL_LOGGER = "gaintune.kernels"
log = logging.getLogger(KERNEL_LOGGER)

# Compile times from an empty cache on the 2-core machine of the README's figures, by
# kind of kernel, the slowest controller's (`benchmarks/cold_start.py`, 2026-12-17: joint
# 4.2-12.3 s, arm start 0.6-0.7 s, arm control 3.1-8.4 s): what "about N s" says.
# The step-metrics kernel's is a guess (it is not in the benchmark).
TYPICAL_COMPILE_S = {"joint": 12.0, "arm start": 1.0, "arm control": 9.0, "metrics": 2.0}


@dataclass(frozen=True)
class Compile:
    """One compilation: which kernel, the typical time, and (once done) the time it took."""

    kernel: str  # e.g. "dosmc joint"
    typical_s: float
    took_s: float | None = None

    @property
    def announcement(self) -> str:
        return (
            f"compiling the {self.kernel} kernel (first run of this code on this machine, "
            f"about {self.typical_s:.0f} s)..."
        )


Callback = Callable[[Compile], None]

_kernels: dict[int, tuple[str, float]] = {}  # id(dispatcher) -> (name, typical seconds)
_callbacks: list[Callback] = []
_lock = threading.Lock()
_installed: list[bool] = []


class _Listener(numba_event.Listener):
    def __init__(self) -> None:
        self._started: dict[int, float] = {}

    def _kernel(self, event: Any) -> tuple[int, str, float] | None:
        dispatcher = (event.data or {}).get("dispatcher")
        known = _kernels.get(id(dispatcher))
        return None if known is None else (id(dispatcher), *known)

    def on_start(self, event: Any) -> None:
        found = self._kernel(event)
        if found is not None:
            key, name, typical = found
            self._started[key] = time.perf_counter()
            _tell(Compile(name, typical))

    def on_end(self, event: Any) -> None:
        found = self._kernel(event)
        if found is not None and found[0] in self._started:
            key, name, typical = found
            _tell(Compile(name, typical, time.perf_counter() - self._started.pop(key)))


def _tell(compile_: Compile) -> None:
    if compile_.took_s is None:
        log.info(compile_.announcement)
    else:
        log.info("compiled the %s kernel in %.1f s", compile_.kernel, compile_.took_s)
    for callback in list(_callbacks):
        callback(compile_)


def register_kernel(dispatcher: Any, name: str, kind: str) -> Any:
    """Announce the compilations of `dispatcher` as the `name` kernel; returns it."""
    with _lock:
        if not _installed:
            numba_event.register("numba:compile", _Listener())
            _installed.append(True)
        _kernels[id(dispatcher)] = (name, TYPICAL_COMPILE_S[kind])
    return dispatcher


@contextmanager
def on_compile(callback: Callback) -> Iterator[None]:
    """Call `callback` at the start and the end of every kernel compilation meanwhile."""
    _callbacks.append(callback)
    try:
        yield
    finally:
        _callbacks.remove(callback)


def bind(template: Callable[..., Any], name: str, **bound: Any) -> types.FunctionType:
    """A copy of `template` named for `name` whose globals include `bound`."""
    namespace = {**template.__globals__, **bound}
    function = types.FunctionType(template.__code__, namespace, f"{template.__name__}_{name}")
    function.__qualname__ = function.__name__
    function.__doc__ = template.__doc__
    return function


def compile_kernel(function: types.FunctionType, name: str, kind: str, cache: bool = True) -> Any:
    """A kernel over a range of chunks, compiled without numba's parfors
    (`sim.parallel` says why) and releasing the GIL, so that `run_over_chunks` can
    spread a run's chunks over threads. Cached by content (`sim.cache`); its compiles
    are announced as the `name` kernel (`register_kernel`)."""
    kernel = nb.njit(cache=cache, nogil=True, error_model="numpy")(function)
    return register_kernel(kernel, name, kind)
