"""Hostile work against a real `gaintune serve`: an iteration too large to wait for, a
cancel and a deadline inside it, a cancel its worker never saw, a server SIGKILLed under
a busy worker (issue 22, items 4 and 7).

Every wait is on a condition with a bound. The large iteration (10,000 candidates of a
60 s scenario: 6e8 control steps, tens of seconds on this machine's cores) is what a
worker that only looks at its job between iterations would finish first; the workers
here stop within a chunk of it, so the job's progress stays at 0, and a cancel or the
deadline ends the job within STOP_BOUND_S, which is the assert.
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import httpx
import pytest

from gaintune.api.db import Database
from gaintune.api.models import Job, JobState
from gaintune.api.store import JobStore
from tests.api.conftest import wait_for
from tests.conftest import Alone
from tests.server import ServerProcess, exited, start_server, worker_pid
from tests.server import wait_until as poll_until

pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc"),
]

# the request-side limits must let the large job through: what is hostile here is its size
LIMITS = {"GAINTUNE_MAX_JOB_STEPS": "1e15"}  # e notation, as the docs write it
STEP = {"kind": "step", "amplitude_rad": 0.1}
WARM_UP = {  # loads the pid kernel into the worker (compiled once, then from the cache)
    "controller": "pid",
    "scenarios": [{"name": "tiny", "duration_s": 0.3, "reference": STEP}],
    "iterations": 1,
    "particles": 2,
}
LARGE_ITERATION = {
    "controller": "pid",
    "scenarios": [{"name": "long", "duration_s": 60.0, "reference": STEP}],
    "iterations": 2,
    "particles": 10_000,
    "seed": 3,
}
MANY_SMALL_ITERATIONS = {
    "controller": "pid",
    "scenarios": [{"name": "short", "duration_s": 0.5, "reference": STEP}],
    "iterations": 5_000,
    "particles": 16,
    "seed": 4,
}
BOUND_S = 30.0  # a guard against a hang (a stop, a process exit), not a speed test
# What the issue asks of a stop: "within a second or two" of the chunk checks. The lease
# thread reads a cancel within CANCEL_POLL_S (1 s; 0.5 s here, the heartbeat's), the
# chunk in progress ends within ~50 ms (`tuner.executor.INTERRUPT_CHUNK_STEPS` a thread)
# and the finish is one write: 3 s leaves a loaded 2-core machine room, and is a fraction
# of the large iteration, so a worker that looked only between iterations fails it.
STOP_BOUND_S = 3.0


def wait_until(
    condition: Callable[[], bool],
    what: str,
    timeout_s: float = BOUND_S,
    explain: Callable[[], str] = lambda: "",
) -> None:
    poll_until(condition, what, timeout_s, explain=explain)


def threads(pid: int) -> str:
    """Each thread of a process: its name, state and the kernel function it waits in."""
    rows = []
    for task in sorted(Path(f"/proc/{pid}/task").glob("*")):
        with contextlib.suppress(OSError):
            state = (task / "stat").read_text().rsplit(")", 1)[1].split()[0]
            wchan = (task / "wchan").read_text() or "-"
            rows.append(f"{task.name} {(task / 'comm').read_text().strip()} {state} {wchan}")
    return f"threads of {pid}:\n" + "\n".join(rows)


def children(pid: int) -> list[int]:
    found: list[int] = []
    for task in Path(f"/proc/{pid}/task").iterdir():
        found += [int(p) for p in (task / "children").read_text().split()]
    return found


def cpu_seconds(pid: int) -> float:
    """The CPU time a process has used (user + system, /proc/PID/stat)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def simulating(pid: int, since: float) -> Callable[[], bool]:
    """True once the worker has spent a second of CPU since `since` (its CPU time then):
    the large iteration's chunks are running, not its claim or its setup."""
    return lambda: cpu_seconds(pid) - since >= 1.0


def ended_within(
    client: httpx.Client, job_id: str, since: float, bound_s: float, why: Callable[[], str]
) -> tuple[dict[str, object], float]:
    """The job once it has ended and the seconds from `since` (time.monotonic()) to when
    this client saw it end; fails if not within `bound_s`."""
    ended: dict[str, object] = {}

    def over() -> bool:
        ended.update(client.get(f"/jobs/{job_id}").json())
        return ended["state"] in ("cancelled", "failed", "succeeded")

    poll_until(over, f"job {job_id} ended", bound_s, poll_s=0.02, explain=why)
    return ended, time.monotonic() - since


@contextlib.contextmanager
def serving(tmp_path: Path, workers: int, **env: str) -> Iterator[tuple[ServerProcess, list[int]]]:
    """A server, and the pids of every worker process it started, all ended afterwards
    (a worker that outlived its server is this test's failure, not the next one's)."""
    server = start_server(tmp_path, workers=workers, **{**LIMITS, **env})
    started: list[int] = []
    try:
        yield server, started
    finally:
        server.stop()
        for pid in started:
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, signal.SIGKILL)


def job_row(server: ServerProcess, job_id: str) -> Job:
    db = Database(f"sqlite:///{(server.data_dir / 'gaintune.sqlite').resolve()}")
    try:
        return JobStore(db).get(job_id)
    finally:
        db.dispose()


def submit(server: ServerProcess, request: dict[str, object]) -> str:
    with server.client() as client:
        answer = client.post("/jobs", json=request)
        assert answer.status_code == 201, answer.text
        return str(answer.json()["id"])


def warm_up(server: ServerProcess) -> None:
    """Run a tiny job (the first run in a process loads the kernel: no chunk before)."""
    with server.client() as client:
        wait_for(client, submit(server, WARM_UP), {"succeeded"}, 600)


def test_a_cancel_during_a_large_iteration_ends_it_within_seconds(
    tmp_path: Path, alone: Alone
) -> None:
    """Cancelled while its chunks run: ended within STOP_BOUND_S of the cancel, no
    iteration finished, and the worker free for the next job."""
    with serving(tmp_path, workers=1) as (server, started):
        started += children(server.process.pid)
        warm_up(server)
        with server.client() as client:
            with alone():  # a stop's time is the assert: no other test's load beside it
                job_id = submit(server, LARGE_ITERATION)
                pid = worker_pid(wait_for(client, job_id, {"running"}))
                wait_until(simulating(pid, cpu_seconds(pid)), "the iteration's chunks running")
                cancelled_at = time.monotonic()
                assert client.post(f"/jobs/{job_id}/cancel").status_code == 200
                job, took_s = ended_within(
                    client, job_id, cancelled_at, STOP_BOUND_S, lambda: server.log_tail()
                )
            assert job["state"] == "cancelled", job
            assert took_s <= STOP_BOUND_S, took_s
            assert job["progress"]["iteration"] == 0  # type: ignore[index]
            assert job["attempts"] == 1
            assert client.get(f"/jobs/{job_id}/result").status_code == 409  # nothing tuned
            # the worker is free again at once
            wait_for(client, submit(server, WARM_UP), {"succeeded"}, BOUND_S)


def test_the_deadline_inside_a_large_iteration_ends_it_within_seconds(
    tmp_path: Path, alone: Alone
) -> None:
    """GAINTUNE_MAX_JOB_SECONDS passes while the first iteration's chunks run (the
    iteration alone takes tens of seconds): the job ends failed, naming the cap, within
    STOP_BOUND_S of its deadline, and no iteration finished."""
    deadline_s = 5.0  # above the warm-up's time (it runs under the same cap)
    with serving(tmp_path, workers=1, GAINTUNE_MAX_JOB_SECONDS=str(deadline_s)) as (
        server,
        started,
    ):
        started += children(server.process.pid)
        warm_up(server)
        with server.client() as client:
            with alone():  # the deadline's time is the assert
                submitted_at = time.monotonic()  # the attempt's clock starts later, at its claim
                job_id = submit(server, LARGE_ITERATION)
                job, took_s = ended_within(
                    client, job_id, submitted_at, deadline_s + STOP_BOUND_S, server.log_tail
                )
            assert job["state"] == "failed", job
            assert deadline_s <= took_s <= deadline_s + STOP_BOUND_S, took_s
            assert "GAINTUNE_MAX_JOB_SECONDS = 5 s reached after 0 of 2 iterations" in str(
                job["error"]
            )
            assert job["progress"]["iteration"] == 0  # type: ignore[index]
            assert job["attempts"] == 1
            assert client.get(f"/jobs/{job_id}/result").status_code == 409
            wait_for(client, submit(server, WARM_UP), {"succeeded"}, BOUND_S)
        row = job_row(server, job_id)
        assert row.state == JobState.FAILED and row.lease_owner is None
        assert row.iteration == 0 and row.history == [] and row.checkpoint is None


def test_a_cancelled_job_stays_cancelled_when_its_worker_is_killed(tmp_path: Path) -> None:
    """The worker is SIGKILLed before it could act on the cancel (the cancel arrives
    while its lease still holds): the respawned worker never claims the job again, the
    next claim marks it cancelled, and no iteration runs after the kill."""
    with serving(tmp_path, workers=1) as (server, started):
        started += children(server.process.pid)
        with server.client() as client:
            job_id = submit(server, MANY_SMALL_ITERATIONS)
            wait_until(
                lambda: client.get(f"/jobs/{job_id}").json()["progress"]["iteration"] >= 2,
                "two iterations done",
                600,
            )
            pid = worker_pid(client.get(f"/jobs/{job_id}").json())
            os.kill(pid, signal.SIGKILL)
            cancel = client.post(f"/jobs/{job_id}/cancel")
            assert cancel.status_code == 200 and cancel.json()["state"] == "running"
            wait_until(lambda: exited(pid), "the killed worker gone")
            at_kill = job_row(server, job_id)
            job = wait_for(client, job_id, {"cancelled", "failed", "succeeded"}, BOUND_S)
            started += children(server.process.pid)  # the respawned worker
            assert job["state"] == "cancelled", job
            assert job["attempts"] == 1  # never claimed again
            # the respawned worker polls the queue: it runs a new job, never the old one
            wait_for(client, submit(server, WARM_UP), {"succeeded"}, 600)
        row = job_row(server, job_id)
        assert row.state == JobState.CANCELLED and row.attempts == 1
        assert row.iteration == at_kill.iteration >= 2
        assert len(row.history) == len(at_kill.history) == at_kill.iteration


def test_workers_of_a_killed_server_exit_and_give_their_job_back(tmp_path: Path) -> None:
    """SIGKILL of `gaintune serve` while one worker is inside a large iteration and the
    other polls: both exit within seconds, the busy one after abandoning its iteration
    and giving the job back to the queue (no lease left behind)."""
    with serving(tmp_path, workers=2) as (server, started):
        started += children(server.process.pid)
        assert len(started) == 2
        warm_up(server)
        job_id = submit(server, LARGE_ITERATION)
        with server.client() as client:
            busy = worker_pid(wait_for(client, job_id, {"running"}))
        assert busy in started
        server.kill()
        for pid in started:
            wait_until(
                lambda pid=pid: exited(pid),  # type: ignore[misc]
                f"worker {pid} exited ({'busy' if pid == busy else 'idle'})",
                explain=lambda pid=pid: f"{threads(pid)}\n{server.log_tail(80)}",  # type: ignore[misc]
            )
        row = job_row(server, job_id)
        assert row.state == JobState.QUEUED and row.lease_owner is None
        assert row.iteration == 0 and row.checkpoint is None
