"""Clocks a test moves itself. The code under test takes its clock as a dependency (the
job store, the lease, the worker), so a lease expires or a heartbeat falls due when the
test says so, not after a sleep that hopes it was long enough."""

from __future__ import annotations

import datetime as dt


class UtcClock:
    """The job store's clock (naive UTC, `api.models.utcnow`'s stand-in)."""

    def __init__(self) -> None:
        self.now = dt.datetime(2026, 1, 1, 12, 0, 0)

    def __call__(self) -> dt.datetime:
        return self.now

    def advance(self, seconds: float) -> None:
        self.now += dt.timedelta(seconds=seconds)


class MonotonicClock:
    """A lease's and a worker's clock (seconds, `time.monotonic`'s stand-in)."""

    def __init__(self, start_s: float = 1000.0) -> None:
        self.now_s = start_s

    def __call__(self) -> float:
        return self.now_s

    def advance(self, seconds: float) -> None:
        self.now_s += seconds
