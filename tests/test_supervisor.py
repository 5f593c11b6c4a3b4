"""`gaintune serve`'s supervisor at shutdown: a worker that ignores SIGTERM is killed at
the deadline instead of holding the shutdown (the graceful path is tested against a real
serve in tests/api/test_service.py)."""

from __future__ import annotations

import logging
import subprocess
import sys
import time

import pytest

from gaintune.service_commands import Supervisor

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
