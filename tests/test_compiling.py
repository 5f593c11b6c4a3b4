"""A compile is announced (`sim.compiling`): on the logger and stderr, to the registered
callbacks, and as a running job's phase. A toy kernel stands in for the simulator's
(the same numba events; it compiles in a fraction of a second)."""

from __future__ import annotations

import logging
from pathlib import Path

import numba as nb
import pytest

from gaintune.api.db import Database, upgrade_schema
from gaintune.api.schemas import JobPublic
from gaintune.api.settings import Settings
from gaintune.api.store import JobStore
from gaintune.api.worker import Worker
from gaintune.console import show_kernel_compiles
from gaintune.sim.compiling import (
    KERNEL_LOGGER,
    TYPICAL_COMPILE_S,
    Compile,
    on_compile,
    register_kernel,
)


def toy_kernel() -> object:
    def double(x: float) -> float:
        return 2.0 * x

    return register_kernel(nb.njit(double), "toy", "joint")


def test_a_compile_is_announced_before_and_timed_after_and_a_loaded_kernel_says_nothing(
    caplog: pytest.LogCaptureFixture,
) -> None:
    kernel = toy_kernel()
    seen: list[Compile] = []
    with caplog.at_level(logging.INFO, logger=KERNEL_LOGGER), on_compile(seen.append):
        assert kernel(2.0) == 4.0  # type: ignore[operator]
        assert kernel(3.0) == 6.0  # type: ignore[operator]  # compiled: no second event
    assert [(e.kernel, e.took_s is None) for e in seen] == [("toy", True), ("toy", False)]
    assert seen[1].took_s is not None and seen[1].took_s > 0.0
    messages = [r.getMessage() for r in caplog.records if r.name == KERNEL_LOGGER]
    assert messages[0].startswith("compiling the toy kernel (first run of this code")
    assert f"about {TYPICAL_COMPILE_S['joint']:.0f} s)" in messages[0]
    assert messages[1].startswith("compiled the toy kernel in ")
    assert len(messages) == 2


def test_the_command_line_prints_compiles_on_stderr(capsys: pytest.CaptureFixture[str]) -> None:
    logger = logging.getLogger(KERNEL_LOGGER)
    handlers, propagate = list(logger.handlers), logger.propagate
    try:
        show_kernel_compiles()
        assert toy_kernel()(1.0) == 2.0  # type: ignore[operator]
    finally:
        logger.handlers[:], logger.propagate = handlers, propagate
    err = capsys.readouterr().err
    assert "compiling the toy kernel" in err and "compiled the toy kernel in" in err


def test_a_running_job_shows_a_compile_as_its_phase(tmp_path: Path) -> None:
    url = f"sqlite:///{tmp_path / 'jobs.sqlite'}"
    upgrade_schema(url)
    store = JobStore(Database(url))
    request = {"controller": "pid", "scenarios": [{"name": "s", "duration_s": 0.1}]}
    job, _ = store.create(request, "pid", "pso", 3)
    claimed = store.claim("w1", 60.0, 3)
    assert claimed is not None
    worker = Worker(Settings(db_url=url, data_dir=tmp_path), "w1")
    phases: list[str | None] = []
    with (
        on_compile(worker._compile_phase(claimed)),
        on_compile(lambda _: phases.append(JobPublic.of(store.get(job.id)).phase)),
    ):
        toy_kernel()(1.0)  # type: ignore[operator]
    assert phases[0] is not None and phases[0].startswith("compiling the toy kernel")
    assert phases[1] is None  # iterating again
    assert JobPublic.of(store.get(job.id)).phase is None
