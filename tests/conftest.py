"""Shared fixtures: small, deterministic scenarios on the UR5 elbow."""

from __future__ import annotations

import fcntl
import os
from collections.abc import Iterator
from pathlib import Path

import pytest

from gaintune.sim.scenario import Scenario, load_scenario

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
    """The `serial` tests first, in their order, the rest after them in theirs. A serial
    test waits for the other process's running test to end and holds that process idle
    while it runs (`_alone_if_serial`): at the start of the run that wait is for the first
    short tests, where in collection order it was for whatever ran beside it (the fuzzer's
    44 s, in one CI log: about a minute of a core idle per run)."""
    items.sort(key=lambda item: item.get_closest_marker("serial") is None)


@pytest.fixture(autouse=True)
def _alone_if_serial(
    request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory
) -> Iterator[None]:
    """Under pytest-xdist (`make test`: -n 2), a test marked `serial` runs while no other
    test does: the other process's tests wait for it, and it for theirs. Such a test
    holds a timing that a second test's load on the 2-core machine would break, not its
    assertion (serve's 5 s budget to stop a niced worker). Without xdist: nothing.

    Locks on files in the folder the processes share (the run's basetemp): every test
    holds `running` shared, a serial one exclusively; `turnstile`, taken on the way in,
    keeps a waiting serial test from being overtaken by the other process's next tests."""
    if "PYTEST_XDIST_WORKER" not in os.environ:
        yield
        return
    folder = tmp_path_factory.getbasetemp().parent
    serial = request.node.get_closest_marker("serial") is not None
    with (
        (folder / "turnstile.lock").open("a") as turnstile,
        (folder / "running.lock").open("a") as running,
    ):
        fcntl.flock(turnstile, fcntl.LOCK_EX)
        fcntl.flock(running, fcntl.LOCK_EX if serial else fcntl.LOCK_SH)
        fcntl.flock(turnstile, fcntl.LOCK_UN)
        try:
            yield
        finally:
            fcntl.flock(running, fcntl.LOCK_UN)
