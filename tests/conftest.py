"""Shared fixtures: small, deterministic scenarios on the UR5 elbow."""

from __future__ import annotations

import fcntl
import os
from collections.abc import Callable, Iterator
from contextlib import AbstractContextManager, contextmanager
from pathlib import Path
from typing import IO

import pytest

from gaintune.sim.scenario import Scenario, load_scenario
from gaintune.startup import collector_paused

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "studies" / "scenarios"
VERTICAL_HOME = [0.0, -1.5708, 0.0, 0.0, 0.0, 0.0]


@pytest.fixture
def nominal_step() -> Scenario:
    """The paper's nominal case as a single 1 rad step of 3 s."""
    return load_scenario(SCENARIOS / "paper_nominal_square.yaml").replace(duration_s=3.0)


@pytest.fixture
def quiet_step() -> Scenario:
    """A 1 rad step without noise, ideal actuator: the cleanest closed loop."""
    return Scenario(
        home=VERTICAL_HOME,
        duration_s=2.0,
        actuator="ideal",
        noise=None,
        reference={"kind": "step", "amplitude_rad": 0.5},
    )


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """The tests that time a section `alone` first, in their order, the rest after them in
    theirs. Waiting for the section, the other processes finish the tests they run and
    start none: at the start of the run that wait is for the first short tests, where in
    collection order it was for whatever ran beside it (the fuzzer's 44 s, in one CI
    log: about a minute of a core idle per run)."""
    items.sort(key=lambda item: "alone" not in getattr(item, "fixturenames", ()))


class Turns:
    """Under pytest-xdist (`make test`: -n 3) every test holds `running` shared while it
    runs; `alone()` trades that for the exclusive lock for the length of a section that
    a second test's load on the 2-core machine would break (a stop's time: serve gives a
    niced worker 5 s), and gives it back after. `turnstile`, taken on the way in, keeps a
    waiting section from being overtaken by the other processes' next tests. Only the
    timed section runs alone: the servers it needs start before it, and what it checks
    afterwards runs beside the other tests again. Without xdist: nothing to wait for.

    Locks on files in the folder the processes share (the run's basetemp)."""

    def __init__(self, folder: Path | None) -> None:
        self.folder = folder
        self.turnstile: IO[str] | None = None
        self.running: IO[str] | None = None

    @contextmanager
    def test(self) -> Iterator[None]:
        """The whole of one test: `running` shared, taken through the turnstile."""
        if self.folder is None:
            yield
            return
        with (
            (self.folder / "turnstile.lock").open("a") as self.turnstile,
            (self.folder / "running.lock").open("a") as self.running,
        ):
            self._take(fcntl.LOCK_SH)
            try:
                yield
            finally:
                fcntl.flock(self.running, fcntl.LOCK_UN)

    @contextmanager
    def alone(self) -> Iterator[None]:
        """A section of the test while no other test runs."""
        if self.running is None:
            yield
            return
        # let go of the shared lock before queueing: two sections upgrading in place
        # would each wait for the other's shared lock
        fcntl.flock(self.running, fcntl.LOCK_UN)
        self._take(fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(self.running, fcntl.LOCK_SH)  # beside the others' tests again

    def _take(self, mode: int) -> None:
        assert self.turnstile is not None and self.running is not None
        fcntl.flock(self.turnstile, fcntl.LOCK_EX)
        fcntl.flock(self.running, mode)
        fcntl.flock(self.turnstile, fcntl.LOCK_UN)


@pytest.fixture(autouse=True)
def _turns(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Turns]:
    shared = "PYTEST_XDIST_WORKER" in os.environ
    turns = Turns(tmp_path_factory.getbasetemp().parent if shared else None)
    with turns.test():
        yield turns


Alone = Callable[[], AbstractContextManager[None]]


@pytest.fixture
def alone(_turns: Turns) -> Alone:
    """`with alone(): ...` runs a timed section while no other test runs (`Turns`)."""
    return _turns.alone


@pytest.hookimpl(wrapper=True)
def pytest_collection(session: pytest.Session) -> object:
    """Collection imports every test module and what they import (the package, FastAPI,
    schemathesis, Playwright...) with the collector paused and frozen after, as the
    command line does (`gaintune.startup`)."""
    with collector_paused():
        return (yield)
