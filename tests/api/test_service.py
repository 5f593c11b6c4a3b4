"""The service end to end: a real `gaintune serve`, real HTTP, a real database."""

from __future__ import annotations

import functools
import json
import os
import re
import signal
import time
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import httpx
import pytest

from gaintune.api.schemas import JobCreate
from gaintune.api.settings import Settings
from gaintune.api.specs import build_spec
from gaintune.sim.runner import simulate
from gaintune.tuner.best_gains import read_best_gains
from gaintune.tuner.results import TuneResult
from gaintune.tuner.tuning import run_tuning
from tests.api.conftest import Server, wait_for
from tests.conftest import ROOT, Alone
from tests.server import start_server, wait_until

pytestmark = pytest.mark.slow

# the request the API's documentation shows (JobCreate's example, on /docs); the tests
# below count on its study and its 4 iterations
QUICK_JOB: dict[str, Any] = JobCreate.model_json_schema()["examples"][0]
assert QUICK_JOB["study"] == "examples/quick" and QUICK_JOB["iterations"] == 4
TINY_SCENARIO = {
    "name": "tiny",
    "duration_s": 0.3,
    "reference": {"kind": "step", "amplitude_rad": 0.1},
}


def job_past(
    client: httpx.Client, job_id: str, iteration: int, poll_s: float = 0.05
) -> dict[str, Any]:
    """The job as first read with `iteration` iterations done; fails naming the job as
    last read if that takes a minute (a guard against a hang, not a speed test)."""
    job: dict[str, Any] = {}

    def reached() -> bool:
        job.update(client.get(f"/jobs/{job_id}").json())
        return int(job["progress"]["iteration"]) >= iteration

    wait_until(
        reached,
        f"job {job_id} past iteration {iteration}",
        60,
        poll_s=poll_s,
        explain=lambda: f"the job as last read: {job}",
    )
    return job


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Server]:
    s = start_server(tmp_path_factory.mktemp("serve"), workers=2)
    yield s
    s.stop()


def test_the_documented_request_runs_to_a_yaml_that_reproduces(
    server: Server, tmp_path: Path
) -> None:
    with server.client() as client:
        created = client.post("/jobs", json=QUICK_JOB)
        assert created.status_code == 201
        body = created.json()
        assert body["state"] == "queued" and body["id"]
        job = client.get(f"/jobs/{body['id']}").json()
        assert job["state"] in {"queued", "running", "succeeded"} and "progress" in job
        job = wait_for(client, body["id"], {"succeeded", "failed"})
        assert job["state"] == "succeeded", job
        assert job["progress"] == {"iteration": 4, "total": 4}
        download = client.get(f"/jobs/{body['id']}/gains.yaml")
        assert download.status_code == 200
        assert download.headers["content-disposition"].startswith("attachment;")
        result = client.get(f"/jobs/{body['id']}/result").json()
        history = client.get(f"/jobs/{body['id']}/history").json()
    assert history["count"] == 4
    path = tmp_path / "pid.yaml"
    path.write_text(download.text)
    best = read_best_gains(path)
    assert best.joint_gains() == result["best_gains"]
    for name, scenario in best.scenarios.items():
        again = simulate(scenario, "pid", best.joint_gains(), weights=best.weights).sample()
        assert again == best.metrics[name] == result["scenarios"][name]
    # the quick study's margins and its delay-margin constraint, as in the YAML
    assert result["robustness"] == best.document["robustness"]["scenarios"]
    assert set(result["robustness"]) == set(best.scenarios)
    assert result["constraints"]["satisfied"] == best.document["constraints"]["satisfied"]
    assert result["constraints"]["misses"].keys() == {"delay_margin_steps"}


@pytest.mark.parametrize(
    ("request_body", "status", "field"),
    [
        ({**QUICK_JOB, "controller": "lqr"}, 422, "controller"),
        ({**QUICK_JOB, "optimizer": "annealing"}, 422, "optimizer"),
        ({**QUICK_JOB, "iterations": -3}, 422, "iterations"),
        ({**QUICK_JOB, "particles": 10_000, "iterations": 100_000}, 422, "budget"),
        ({**QUICK_JOB, "weights": {"rise_time": float("nan")}}, 422, "weights"),
        ({**QUICK_JOB, "weights": {"rise_tme": 1.0}}, 422, "rise_tme"),
        ({**QUICK_JOB, "study": "../../etc/passwd"}, 422, "study"),
        ({**QUICK_JOB, "options": {"storage": "sqlite:////tmp/x.db"}}, 422, "options"),
        ({**QUICK_JOB, "options": {"inertia": 1}}, 422, "options"),
        ({"controller": "pid"}, 422, "study or scenarios"),
        ({"controller": "pid", "scenarios": [{"duration_s": -1}]}, 422, "duration_s"),
        (
            {"controller": "pid", "scenarios": [{"control_delay_steps": 1.5}]},
            422,
            "control_delay_steps",
        ),
        ({"controller": "pid", "scenarios": [{"file": "/etc/passwd"}]}, 422, "file"),
        ({"controller": "pid", "scenarios": [{"robot": "r2d2"}]}, 422, "scenarios.0: robot"),
        ({"controller": "pid", "scenarios": [{"joint": "knee"}]}, 422, "scenarios.0: joint"),
        ({"controller": "pid", "scenarios": [{"home": [0.0, 1.0]}]}, 422, "scenarios.0: home"),
        (
            {"controller": "pid", "scenarios": [{"payload": {"frame": "hand"}}]},
            422,
            "payload.frame",
        ),
        (
            {"controller": "dosmc", "scenarios": [{"initial_state": {"command_nm": 5.0}}]},
            422,
            "scenarios.0: initial_state.command_nm",
        ),
        (
            {"controller": "pid", "scenarios": [{"initial_state": {"command_nm": 1e308}}]},
            422,
            "scenarios.0: initial_state.command_nm: 1e+308 Nm is beyond",
        ),
        (
            {
                "controller": "dosmc",
                "scenarios": [{}],
                "validation": [{"name": "held-out", "initial_state": {"command_nm": 5.0}}],
            },
            422,
            "validation.0: initial_state.command_nm",
        ),
    ],
)
def test_bad_input_is_a_4xx_naming_the_field(
    server: Server, request_body: dict[str, object], status: int, field: str
) -> None:
    with server.client() as client:
        response = client.post(
            "/jobs", content=json.dumps(request_body), headers={"content-type": "application/json"}
        )
    assert response.status_code == status, response.text
    assert field in json.dumps(response.json()["detail"])


def test_malformed_json_unknown_job_and_oversized_bodies(server: Server) -> None:
    with server.client() as client:
        bad = client.post(
            "/jobs", content=b'{"controller": ', headers={"content-type": "application/json"}
        )
        assert bad.status_code == 422
        assert client.get("/jobs/not-a-job").status_code == 404
        assert client.post("/jobs/not-a-job/cancel").status_code == 404
        assert client.get("/jobs/not-a-job/gains.yaml").status_code == 404
        huge = client.post(
            "/jobs", content=b"x" * (300 * 1024), headers={"content-type": "application/json"}
        )
        assert huge.status_code == 413
        assert client.get("/healthz").json()["status"] == "ok"


def test_cancel_a_running_job_keeps_its_best_so_far(server: Server) -> None:
    long_job = {**QUICK_JOB, "controller": "dosmc", "iterations": 400, "particles": 64}
    with server.client() as client:
        job_id = client.post("/jobs", json=long_job).json()["id"]
        job_past(client, job_id, 2)
        assert client.post(f"/jobs/{job_id}/cancel").status_code == 200
        job = wait_for(client, job_id, {"cancelled"})
        assert 2 <= job["progress"]["iteration"] < 400  # type: ignore[index]
        result = client.get(f"/jobs/{job_id}/result").json()
        assert result["stopped_early"] is True and result["best_gains"]
        assert client.post(f"/jobs/{job_id}/cancel").status_code == 409


def test_fifty_concurrent_submissions_are_stored_and_finish(server: Server) -> None:
    job = {"controller": "pid", "scenarios": [TINY_SCENARIO], "iterations": 1, "particles": 2}

    def submit(i: int) -> int:
        with httpx.Client(base_url=server.url, timeout=60) as client:
            response = client.post("/jobs", json={**job, "seed": i})
            assert response.status_code == 201, response.text
            return i

    with ThreadPoolExecutor(max_workers=25) as pool:
        assert sorted(pool.map(submit, range(50))) == list(range(50))
    mine: list[dict[str, Any]] = []  # the 50 jobs, as last read
    with server.client() as api:

        def all_succeeded() -> bool:
            jobs = api.get("/jobs", params={"limit": 500}).json()["data"]
            mine[:] = [j for j in jobs if j["request"].get("scenarios") == [TINY_SCENARIO]]
            return len(mine) == 50 and all(j["state"] == "succeeded" for j in mine)

        wait_until(
            all_succeeded,
            "the 50 jobs succeeded",
            180,
            poll_s=0.2,
            explain=lambda: f"their states: {sorted(j['state'] for j in mine)}",
        )
    assert sorted(j["request"]["seed"] for j in mine) == list(range(50))


def test_catalogue_lists_controllers_scenarios_and_studies(server: Server) -> None:
    with server.client() as client:
        controllers = client.get("/controllers").json()
        catalogue = client.get("/scenarios").json()
    assert [c["name"] for c in controllers] == ["pid", "smc", "ladrc", "dosmc", "ros2_pid"]
    kp = controllers[0]["gains"][0]
    assert kp["name"] == "kp" and kp["scale"] == "log" and kp["unit"] == "Nm/rad"
    assert "examples/quick" in catalogue["studies"]
    assert "paper_nominal_square" in catalogue["scenarios"]
    assert "duration_s" in catalogue["scenario_schema"]["properties"]
    assert "c1" in catalogue["optimizers"]["pso"]


def uninterrupted(request: dict[str, object]) -> TuneResult:
    """The in-process run of a job's request from start to end without a stop: the
    oracle a resumed job must equal."""
    return _uninterrupted(json.dumps(request, sort_keys=True))


@functools.cache
def _uninterrupted(request: str) -> TuneResult:
    """Deterministic for a request (its seed): the signal test's two cases (SIGTERM,
    SIGINT) share one run of their common request instead of tuning it twice."""
    spec = build_spec(JobCreate.model_validate(json.loads(request)), ROOT / "studies")
    return run_tuning(spec)


def command_line(pid: int) -> list[str]:
    return Path(f"/proc/{pid}/cmdline").read_text().split("\0")[:-1]


def test_a_killed_worker_is_replaced_and_its_job_resumed_exactly(tmp_path: Path) -> None:
    """The first worker was forked from serve (serve's command line, its own name); the
    one that replaces it is a new `gaintune worker`, and resumes the job to the result
    of an uninterrupted run."""
    server = start_server(tmp_path, workers=1)
    request = {**QUICK_JOB, "controller": "dosmc", "iterations": 25, "particles": 96, "seed": 7}
    try:
        with server.client() as client:
            job_id = client.post("/jobs", json=request).json()["id"]
            job = job_past(client, job_id, 3, poll_s=0.02)
            worker_pid = int(job["worker"].split(":")[1])
            assert command_line(worker_pid) == command_line(server.process.pid)
            assert Path(f"/proc/{worker_pid}/comm").read_text() == "gaintune-worker\n"
            os.kill(worker_pid, signal.SIGKILL)
            job = wait_for(client, job_id, {"succeeded", "failed"}, timeout_s=180)
            assert job["state"] == "succeeded", job
            assert job["attempts"] == 2  # claimed again after the lease expired
            result = client.get(f"/jobs/{job_id}/result").json()
            history = client.get(f"/jobs/{job_id}/history").json()["data"]
        # started by serve's supervisor thread: a child of that thread's task
        tasks = Path(f"/proc/{server.process.pid}/task").glob("*/children")
        (replacement,) = [pid for task in tasks for pid in task.read_text().split()]
        assert command_line(int(replacement))[-3:] == ["-m", "gaintune", "worker"]
    finally:
        server.stop()
    whole = uninterrupted(request)
    assert result["best_gains"] == whole.best_gains
    assert result["best_objective"] == whole.best_objective
    assert [h["best_objective"] for h in history] == [h.best_objective for h in whole.history]


def test_killing_and_restarting_the_server_loses_nothing(tmp_path: Path) -> None:
    first = start_server(tmp_path, workers=1)
    with first.client() as client:
        done_id = client.post("/jobs", json=QUICK_JOB).json()["id"]
        wait_for(client, done_id, {"succeeded"})
    first.kill()
    idle = start_server(tmp_path, workers=0)  # no workers: a new job stays queued
    with idle.client() as client:
        assert client.get(f"/jobs/{done_id}").json()["state"] == "succeeded"
        queued_id = client.post("/jobs", json=QUICK_JOB).json()["id"]
        assert client.get(f"/jobs/{queued_id}").json()["state"] == "queued"
    idle.kill()
    last = start_server(tmp_path, workers=1)
    try:
        with last.client() as client:
            assert client.get(f"/jobs/{done_id}/result").status_code == 200
            wait_for(client, queued_id, {"succeeded"})
            assert client.get("/jobs").json()["count"] == 2
    finally:
        last.stop()


# issue 26: SIGTERM drains within 5 s by default (GAINTUNE_SHUTDOWN_SECONDS, after which
# serve kills a worker still busy); the test's servers keep that default
SHUTDOWN_S = Settings.model_fields["shutdown_seconds"].default
assert SHUTDOWN_S == 5.0
HANG_GUARD_S = 30.0  # a serve that never exits fails the test, not the suite


def shutdown_steps(log_path: Path) -> list[dict[str, str]]:
    """What serve and its workers logged from the signal on, in order."""
    lines = [json.loads(line) for line in log_path.read_text().splitlines() if line[:1] == "{"]
    ours = [line for line in lines if line["logger"] in ("gaintune.serve", "gaintune.worker")]
    first = next(i for i, line in enumerate(ours) if "stopping intake" in line["message"])
    return ours[first:]


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_a_signal_stops_serve_gracefully_and_the_next_start_resumes_exactly(
    tmp_path: Path, sig: signal.Signals, alone: Alone
) -> None:
    """SIGTERM (or Ctrl-C's SIGINT) to `serve`: it logs each step on the way down, the
    worker stops inside its iteration, keeps the checkpoint, gives the job back (queued,
    no lease) and exits cleanly; the next start finishes the job with the result of an
    uninterrupted run (checked after SIGTERM)."""
    # long enough that the signal always lands mid-run: it is sent once iteration 3 is
    # seen (polled every 20 ms), and the worker stops within a chunk of its iteration;
    # 40 iterations of 96 particles are 2 s at full speed (about 20 a second here)
    iterations = 40
    request = {
        **QUICK_JOB,
        "controller": "dosmc",
        "iterations": iterations,
        "particles": 96,
        "seed": 9,
    }
    first = start_server(tmp_path, workers=1)
    # serve gives a niced worker 5 s to stop: no second test's load beside it
    with alone(), first.client() as client:
        job_id = client.post("/jobs", json=request).json()["id"]
        job_past(client, job_id, 3, poll_s=0.02)
        signalled = time.monotonic()
        first.process.send_signal(sig)
        first.process.wait(HANG_GUARD_S)
        took_s = time.monotonic() - signalled  # to its exit, as a supervisor sees it
    idle = start_server(tmp_path, workers=0)
    try:
        with idle.client() as client:
            job = client.get(f"/jobs/{job_id}").json()
    finally:
        idle.stop()
    assert job["state"] == "queued" and job["worker"] is None, job
    assert 3 <= job["progress"]["iteration"] < iterations and job["attempts"] == 1
    expected = [
        f"{sig.name}: stopping intake",
        "stopping 1 worker(s); each gives its job back to the queue",
        f"job {job_id} back to the queue, to resume after iteration "
        f"{job['progress']['iteration']} (its checkpoint)",
        "stopped",  # the worker
        "worker 0 (pid",  # its process, as serve saw it end
        "stopped, ",  # serve itself
    ]
    logged = shutdown_steps(first.log_path)
    assert not any("request_id" in line for line in logged)  # no request's doing
    steps = [line["message"] for line in logged]
    assert len(steps) == len(expected), steps
    for step, part in zip(steps, expected, strict=True):
        assert part in step, steps
    assert steps[4].endswith("exited with 0"), steps  # it gave its job back: not killed
    # within the default budget, by the clock of the test and by serve's own last line
    last_line = re.fullmatch(r"stopped, ([0-9.]+) s after the signal", steps[5])
    assert last_line, steps
    logged_s = float(last_line[1])  # rounded to 0.1 s
    assert logged_s <= took_s + 0.05 and took_s < SHUTDOWN_S, (logged_s, took_s)
    if sig is signal.SIGINT:
        # what the next start does with the job given back does not depend on the signal
        # that stopped its worker: SIGTERM's case checks it
        return
    last = start_server(tmp_path, workers=1)
    try:
        with last.client() as client:
            job = wait_for(client, job_id, {"succeeded", "failed"}, timeout_s=180)
            assert job["state"] == "succeeded", job
            result = client.get(f"/jobs/{job_id}/result").json()
    finally:
        last.stop()
    whole = uninterrupted(request)
    assert result["best_gains"] == whole.best_gains
    assert result["best_objective"] == whole.best_objective


def test_a_token_guards_mutations_only(tmp_path: Path) -> None:
    server = start_server(tmp_path, workers=0, GAINTUNE_API_TOKEN="s3cret")
    try:
        with (
            server.client() as anonymous,
            server.client("wrong") as wrong,
            server.client("s3cret") as right,
        ):
            assert anonymous.post("/jobs", json=QUICK_JOB).status_code == 401
            assert wrong.post("/jobs", json=QUICK_JOB).status_code == 401
            created = right.post("/jobs", json=QUICK_JOB)
            assert created.status_code == 201
            job_id = created.json()["id"]
            assert wrong.post(f"/jobs/{job_id}/cancel").status_code == 401
            assert anonymous.get(f"/jobs/{job_id}").status_code == 200  # reads stay open
            assert right.post(f"/jobs/{job_id}/cancel").json()["state"] == "cancelled"
    finally:
        server.stop()


def test_postgresql_two_workers_twenty_jobs_each_run_exactly_once(
    postgres_url: str, tmp_path: Path
) -> None:
    # what is asserted is the claim (no job taken by both workers at once), not a
    # takeover: a lease long enough that a heartbeat late on a loaded machine (the tests'
    # 3 s lease, heartbeats every 0.5 s; seen with a load of 9 on the 2 cores) does not
    # let the other worker take the job over, as it then rightly would
    server = start_server(tmp_path, workers=2, db=postgres_url, GAINTUNE_LEASE_SECONDS="60")
    job = {"controller": "smc", "scenarios": [TINY_SCENARIO], "iterations": 3, "particles": 4}
    try:
        with server.client() as client:
            ids = [client.post("/jobs", json={**job, "seed": i}).json()["id"] for i in range(20)]
            jobs = [wait_for(client, i, {"succeeded", "failed"}, timeout_s=180) for i in ids]
            histories = [client.get(f"/jobs/{i}/history").json()["data"] for i in ids]
    finally:
        server.stop()
    assert all(j["state"] == "succeeded" for j in jobs)
    assert all(j["attempts"] == 1 for j in jobs)  # never claimed twice
    assert all([h["iteration"] for h in history] == [1, 2, 3] for history in histories)
