"""`gaintune serve`'s supervisor at shutdown: a worker that ignores SIGTERM is killed at
the deadline instead of holding the shutdown (the graceful path is tested against a real
serve in tests/api/test_service.py); a worker orphaned by a killed serve exits even when
it cannot stop; a worker asked where it is (SIGUSR1) says so in its log."""

from __future__ import annotations

import logging
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from gaintune.service_commands import Supervisor
from tests.conftest import ROOT
from tests.server import process_report, wait_until

# the child's 120 s sleep is the point: a worker that ignores SIGTERM and stays busy
STUBBORN = (
    "import signal, time; signal.signal(signal.SIGTERM, signal.SIG_IGN); "
    "print('ready', flush=True); time.sleep(120)"
)


def test_a_worker_still_busy_at_the_deadline_is_killed_and_logged(
    caplog: pytest.LogCaptureFixture,
) -> None:
    supervisor = Supervisor(1, {})
    stubborn = subprocess.Popen([sys.executable, "-c", STUBBORN], stdout=subprocess.PIPE)
    assert stubborn.stdout is not None and stubborn.stdout.readline() == b"ready\n"
    supervisor.processes = [stubborn]
    caplog.set_level(logging.INFO, logger="gaintune.serve")
    deadline = time.monotonic() + 0.5
    supervisor.stop(deadline)
    assert stubborn.returncode == -9  # SIGKILL: SIGTERM was ignored
    # a hang guard, not a speed test: stop() must not wait for the sleep's 120 s
    assert time.monotonic() - deadline < 30
    messages = [r.getMessage() for r in caplog.records]
    assert messages[0] == "stopping 1 worker(s); each gives its job back to the queue"
    assert "still busy at the shutdown deadline; killed" in messages[1]
    assert messages[2].endswith("exited with -9")


# the child's 120 s sleep is the point: a stuck main thread that looks at no stop flag
ORPHAN = (
    "import threading, time; from gaintune.api.worker import watch_supervisor; "
    "watch_supervisor(threading.Event(), 0.5); print('orphaned', flush=True); time.sleep(120)"
)


def test_an_orphaned_worker_that_cannot_stop_exits_with_its_stacks_in_the_log() -> None:
    """A worker whose `gaintune serve` is gone and whose main thread is stuck (here in a
    120 s sleep, which looks at no stop flag) still exits after GAINTUNE_ORPHAN_SECONDS,
    and writes where every thread was first."""
    not_my_parent = {**os.environ, "GAINTUNE_SUPERVISOR_PID": str(os.getpid() + 1_000_000)}
    started = time.monotonic()
    done = subprocess.run(
        [sys.executable, "-c", ORPHAN], env=not_my_parent, capture_output=True, timeout=60
    )
    assert done.stdout == b"orphaned\n"
    assert done.returncode == 1, done.stderr  # faulthandler's exit, not the sleep's end
    assert time.monotonic() - started < 60  # a hang guard, not a speed test
    stacks = done.stderr.decode()
    assert "Timeout (0:00:00.500000)!" in stacks and "(most recent call first)" in stacks
    assert 'File "<string>", line 1 in <module>' in stacks  # the stuck main thread


def test_a_worker_writes_its_stacks_to_its_log_on_sigusr1_and_runs_on(tmp_path: Path) -> None:
    """`kill -USR1` on a real `gaintune worker` (idle, polling its queue): where each of
    its threads is, in its log, and the worker still polls and stops on SIGTERM."""
    log_path = tmp_path / "worker.log"
    with log_path.open("wb") as log:
        worker = subprocess.Popen(
            [sys.executable, "-m", "gaintune", "worker", "--db", f"sqlite:///{tmp_path}/q.db"],
            cwd=ROOT,
            stdout=log,
            stderr=log,
        )
    try:
        wait_until(lambda: b"polling" in log_path.read_bytes(), "the worker polls", 60)
        report = process_report(worker.pid, log_path)
        assert "State:\tS" in report or "State:\tR" in report, report
        assert "(most recent call first)" in report, report
        assert "in run_forever" in report, report  # the main thread, where it polls
        assert worker.poll() is None, report  # SIGUSR1 did not end it
    finally:
        worker.terminate()
        worker.wait(30)
    assert worker.returncode == 0, log_path.read_text()
    assert b"stopped" in log_path.read_bytes()
