"""The Python client and the remote command line.

Retries against httpx's mock transport (fast); the commands against a real
`gaintune serve`, including a server killed and restarted while `gaintune wait` polls.
"""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import httpx
import pytest

from gaintune.client import Client, ServiceError
from tests.api.conftest import wait_for
from tests.conftest import ROOT
from tests.server import (
    ServerProcess,
    exited,
    process_report,
    start_server,
    wait_until,
    worker_pid,
)

QUICK = ["--controller", "pid", "--iterations", "3", "--particles", "4", "--seed", "1"]


def scripted(
    *answers: httpx.Response | Exception,
) -> tuple[httpx.MockTransport, list[httpx.Request]]:
    """A transport that gives the answers in order and records the requests."""
    seen: list[httpx.Request] = []
    queue = list(answers)

    def handle(request: httpx.Request) -> httpx.Response:
        seen.append(request)
        answer = queue.pop(0)
        if isinstance(answer, Exception):
            raise answer
        return answer

    return httpx.MockTransport(handle), seen


def test_a_submission_is_retried_with_one_idempotency_key_through_errors() -> None:
    transport, seen = scripted(
        httpx.ConnectError("refused"),
        httpx.Response(503, json={"detail": "the database is unavailable; try again"}),
        httpx.Response(429, json={"detail": "rate limit"}, headers={"Retry-After": "3"}),
        httpx.Response(201, json={"id": "abc", "state": "queued"}),
    )
    sleeps: list[float] = []
    client = Client("http://service", transport=transport, sleep=sleeps.append, backoff_s=0.1)
    assert client.submit({"controller": "pid", "study": "examples/quick"})["id"] == "abc"
    keys = {request.headers["idempotency-key"] for request in seen}
    assert len(seen) == 4 and len(keys) == 1  # the same key on every attempt
    assert sleeps == [0.1, 0.2, 3.0]  # backoff, then the server's Retry-After


def test_a_refusal_is_not_retried_and_names_the_field() -> None:
    detail = [{"field": "controller", "msg": "'lqr' is not registered", "type": "value_error"}]
    transport, seen = scripted(httpx.Response(422, json={"detail": detail}))
    client = Client("http://service", transport=transport, sleep=lambda _: None)
    with pytest.raises(ServiceError, match="422.*controller") as refused:
        client.submit({"controller": "lqr", "study": "examples/quick"})
    assert refused.value.status == 422 and refused.value.detail == detail and len(seen) == 1


def test_an_unreachable_service_fails_after_the_retries() -> None:
    transport, seen = scripted(*[httpx.ConnectError("refused")] * 3)
    client = Client("http://service", transport=transport, retries=2, sleep=lambda _: None)
    with pytest.raises(ServiceError, match="did not answer: ConnectError"):
        client.get("some-job")
    assert len(seen) == 3


def gaintune(*args: str, timeout_s: float = 180.0) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "gaintune", *args],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=timeout_s,
        env={**os.environ, "COLUMNS": "200"},
    )


@pytest.mark.slow
def test_submit_wait_jobs_and_download_against_a_real_server(tmp_path: Path) -> None:
    server = start_server(tmp_path / "serve", workers=1)
    try:
        out = tmp_path / "best.yaml"
        done = gaintune(
            "submit", "examples/quick", *QUICK, "--server", server.url, "--wait", "--out", str(out)
        )
        assert done.returncode == 0, done.stderr
        job_id = done.stdout.split()[1]
        with server.client() as client:
            assert out.read_text() == client.get(f"/jobs/{job_id}/gains.yaml").text
        listed = gaintune("jobs", "--server", server.url)
        assert listed.returncode == 0 and job_id in listed.stdout and "succeeded" in listed.stdout
        downloaded = gaintune("download", job_id, "--server", server.url)
        assert downloaded.stdout == out.read_text()
        by_prefix = gaintune("download", job_id[:8], "--server", server.url)
        assert by_prefix.returncode == 0 and by_prefix.stdout == out.read_text()
        waited = gaintune("wait", job_id[:6], "--server", server.url)
        assert waited.returncode == 0, waited.stderr
        too_short = gaintune("wait", job_id[:3], "--server", server.url)
        assert too_short.returncode == 2 and too_short.stderr.count("\n") == 1
        assert "job_id" in too_short.stderr and "too short" in too_short.stderr
        local = gaintune(
            "submit",
            str(ROOT / "studies/examples/quick.yaml"),
            *QUICK,
            "--server",
            server.url,
            "--wait",
        )
        assert local.returncode == 0, local.stderr  # a local study file, sent inline
        refused = gaintune(
            "submit", "examples/quick", "--controller", "lqr", "--server", server.url
        )
        assert refused.returncode == 2 and refused.stderr.count("\n") == 1
        assert "controller" in refused.stderr and "Traceback" not in refused.stderr
    finally:
        server.stop()


def test_the_jobs_table_shows_every_id_whole_on_a_narrow_terminal() -> None:
    from rich.console import Console

    from gaintune.remote_commands import jobs_table

    job_id = "3f2a9c1e-1234-4abc-8def-0123456789ab"
    job = {
        "id": job_id,
        "state": "succeeded",
        "controller": "ros2_pid",
        "optimizer": "nsga2",
        "progress": {"iteration": 20, "total": 20},
        "best_objective": 5.1234,
        "created_at": "2026-12-17T17:40:01.123456Z",
    }
    narrow = Console(width=80, record=True)
    narrow.print(jobs_table({"count": 1, "data": [job]}))
    assert job_id in narrow.export_text()


def knocked_on(port: int, timeout_s: float) -> bool:
    """Stand in for a server that is down until a client connects, and answer nothing
    (the connection is closed): a poll saw the outage, rather than a sleep hoping one
    would."""
    with socket.create_server(("127.0.0.1", port)) as stand_in:  # SO_REUSEADDR on POSIX
        stand_in.settimeout(timeout_s)
        try:
            connection, _ = stand_in.accept()
        except TimeoutError:
            return False
        connection.close()
        return True


def where_it_stood(
    server: ServerProcess, job_id: str, servers: list[ServerProcess], waited: str
) -> str:
    """The job as the server has it, what `wait` printed and the end of each server's log."""
    try:
        with server.client() as client:
            job = client.get(f"/jobs/{job_id}").json()
        job.pop("history", None)
        state = json.dumps(job)
    except httpx.HTTPError as e:
        state = f"the server did not answer: {e!r}"
    logs = [s.log_tail() for s in servers]
    return "\n".join(
        [f"`wait` did not return; the job: {state}", f"`wait`: {waited[-2000:]}", *logs]
    )


@pytest.mark.slow
def test_wait_follows_a_job_through_a_server_restart(tmp_path: Path) -> None:
    data = tmp_path / "serve"
    first = start_server(data, workers=1)
    port = int(first.url.rsplit(":", 1)[1])
    request = {
        "controller": "dosmc",
        "study": "examples/quick",
        "optimizer": "pso",
        # long enough to be cut by the kill below (~1 s per 20 here), which comes once
        # iteration 3 is seen; the worker dies with its server (PR_SET_PDEATHSIG)
        "iterations": 50,
        "particles": 96,
        "seed": 5,
    }
    with first.client() as client:
        job_id = client.post("/jobs", json=request).json()["id"]
    waiting = subprocess.Popen(
        [sys.executable, "-m", "gaintune", "wait", job_id, "--server", first.url],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        with first.client() as client:  # kill only once the job is under way, not at a guess
            # on a cold kernel cache the worker first compiles DOSMC's kernel (tens of
            # seconds on a busy 2-core machine): a guard against a hang, not a speed test
            # polled four times a second: the API's rate limit (600 a minute) stays clear
            deadline = time.monotonic() + 240
            while True:
                answer = client.get(f"/jobs/{job_id}")
                assert answer.status_code == 200, answer.text
                if answer.json()["progress"]["iteration"] >= 3:
                    break
                assert time.monotonic() < deadline
                time.sleep(0.25)
        old_worker = worker_pid(answer.json())
        first.kill()  # the server and its worker go away while `wait` polls
        wait_until(
            lambda: exited(old_worker),
            "the killed server's worker exited",
            60,
            # where the orphan is, and its log (with its stacks, if its watchdog fired)
            explain=lambda: first.log_tail(80) + "\n" + process_report(old_worker, first.log_path),
        )
        assert waiting.poll() is None, "`wait` ended while its server was down"
        assert knocked_on(port, 60), "`wait` did not poll while its server was down"
    except BaseException:
        waiting.kill()
        first.stop()  # a failed wait must not leave the server tuning for the rest of the run
        raise
    second = start_server(data, workers=1, port=port)
    try:
        try:
            _, errors = waiting.communicate(timeout=240)
        except subprocess.TimeoutExpired:  # say where it stood, not only that it timed out
            waiting.kill()
            output, errors = waiting.communicate()
            pytest.fail(where_it_stood(second, job_id, [first, second], output + errors))
        assert waiting.returncode == 0, errors
        with second.client() as client:
            job = wait_for(client, job_id, {"succeeded", "failed"})
        assert job["state"] == "succeeded" and job["attempts"] == 2, json.dumps(job)
    finally:
        second.stop()
