"""Latency of the API while both cores are busy tuning, and small-job throughput.

    python -m benchmarks.service_load [--json] [--reads 400] [--writes 60]

Starts `gaintune serve --workers 2` on a loopback port with a fresh SQLite database.
Phase 1 (baseline, same run): p50/p95 of GET /jobs/{id} and POST /jobs while the workers
run only the small jobs the load submits. Phase 2: jobs per minute for small jobs.
Phase 3: the same bounded load while two long tuning jobs keep both workers (and both
cores) busy. Reads are the goal: p95 under 50 ms while tuning. Phase 4, still tuning:
GET /jobs/{id} from 1, 2, 4, 8 and 16 client threads, the requests per second each
sustains and its p95: the highest rate with p95 under 50 ms is what one `serve` takes.
Phase 5: the 429 path, on a second server whose rate limit refuses all but the first
request of a minute: the p50/p95 of a refusal against that of a read.
Phase 6, the dashboard, on a third server holding 200 finished jobs (four real ones
tuned on the quick study, the rest copies of them): the server time (`Server-Timing`)
of the jobs page, its shell and `GET /jobs?limit=200`, against a single job's read; and
of `GET /jobs/{id}/responses`, the first one (the API process loads the kernels), warm
for a job not yet cached, and cached. Goals: the page under 300 ms, responses under 1 s
warm. `--dashboard-only` runs this phase alone.

`--hostile` runs instead the phases of `benchmarks.hostile_load` (issue 22): a benign
client's read p95 alternating idle and under a stream of hostile requests, under the
default rate limit, with it lifted, and beside a stream of harmless requests, and the
API process's RSS; `--rounds` and `--window` set its alternation.
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import statistics
import tempfile
import time
import uuid
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import httpx

from benchmarks import hostile_load
from gaintune.api.db import Database
from gaintune.api.models import Job, JobState
from tests.server import start_server

ROOT = Path(__file__).resolve().parents[1]


LONG_JOB = {
    "controller": "dosmc",
    "study": "paper/nominal",
    "iterations": 2000,
    "particles": 64,
    "seed": 1,
}
SMALL_SCENARIO = {
    "name": "small",
    "duration_s": 0.5,
    "reference": {"kind": "step", "amplitude_rad": 0.1},
}
SMALL_JOB = {"controller": "pid", "scenarios": [SMALL_SCENARIO], "iterations": 2, "particles": 8}
CLIENTS = 4


def percentile(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, round(q * (len(ordered) - 1)))]


def timed(client: httpx.Client, method: str, path: str, **kwargs: object) -> float:
    start = time.perf_counter()
    response = client.request(method, path, **kwargs)  # type: ignore[arg-type]
    took = (time.perf_counter() - start) * 1000.0
    response.raise_for_status()
    return took


def load(url: str, job_id: str, reads: int, writes: int) -> dict[str, float]:
    """Bounded load from CLIENTS threads: `reads` GETs and `writes` POSTs in all."""

    def worker(share: int) -> tuple[list[float], list[float]]:
        read_ms: list[float] = []
        write_ms: list[float] = []
        with httpx.Client(base_url=url, timeout=30) as client:
            for i in range(reads // CLIENTS):
                read_ms.append(timed(client, "GET", f"/jobs/{job_id}"))
                if i % max(1, reads // max(1, writes)) == 0 and len(write_ms) < writes // CLIENTS:
                    write_ms.append(
                        timed(
                            client, "POST", "/jobs", json={**SMALL_JOB, "seed": share * 10_000 + i}
                        )
                    )
        return read_ms, write_ms

    with ThreadPoolExecutor(CLIENTS) as pool:
        parts = list(pool.map(worker, range(CLIENTS)))
    read_ms = [x for r, _ in parts for x in r]
    write_ms = [x for _, w in parts for x in w]
    return {
        "read_p50_ms": statistics.median(read_ms),
        "read_p95_ms": percentile(read_ms, 0.95),
        "write_p50_ms": statistics.median(write_ms),
        "write_p95_ms": percentile(write_ms, 0.95),
        "reads": len(read_ms),
        "writes": len(write_ms),
    }


def read_rate(url: str, job_id: str, clients: int, per_client: int) -> dict[str, float]:
    """Requests per second and p95 of GET /jobs/{id} from `clients` threads at once."""

    def reader(_: int) -> list[float]:
        with httpx.Client(base_url=url, timeout=30) as client:
            return [timed(client, "GET", f"/jobs/{job_id}") for _ in range(per_client)]

    start = time.perf_counter()
    with ThreadPoolExecutor(clients) as pool:
        times = [t for part in pool.map(reader, range(clients)) for t in part]
    seconds = time.perf_counter() - start
    return {"clients": clients, "rps": len(times) / seconds, "p95_ms": percentile(times, 0.95)}


def refusal_cost(data: Path, requests: int) -> dict[str, float]:
    """p50/p95 of a 429 (a server limiting every client to one request a minute)."""
    server = start_server(data, workers=0, GAINTUNE_RATE_LIMIT_PER_MINUTE="1")
    try:
        with server.client() as client:
            refused: list[float] = []
            for _ in range(requests):
                start = time.perf_counter()
                response = client.get("/controllers")
                if response.status_code == 429:
                    refused.append((time.perf_counter() - start) * 1000.0)
    finally:
        server.stop()
    return {
        "refused_p50_ms": statistics.median(refused),
        "refused_p95_ms": percentile(refused, 0.95),
        "refused": len(refused),
    }


def wait_running(client: httpx.Client, ids: list[str], timeout_s: float = 60) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if all(client.get(f"/jobs/{i}").json()["state"] == "running" for i in ids):
            return
        time.sleep(0.1)
    raise RuntimeError("the long jobs did not start")


def small_job_throughput(client: httpx.Client, count: int, margins: bool = True) -> float:
    """Small jobs per minute; with `margins`, each also measures its best gains' margins
    (the service's default since the robustness work), else tuning alone."""
    start = time.perf_counter()
    ids = [
        client.post("/jobs", json={**SMALL_JOB, "seed": 900_000 + i, "robustness": margins}).json()[
            "id"
        ]
        for i in range(count)
    ]
    for job_id in ids:
        while client.get(f"/jobs/{job_id}").json()["state"] not in ("succeeded", "failed"):
            time.sleep(0.05)
    return count / ((time.perf_counter() - start) / 60.0)


DASHBOARD_JOBS = 200
CONTROLLERS = ("pid", "smc", "ladrc", "dosmc")
TUNED = [{"controller": c, "study": "examples/quick", "seed": 1} for c in CONTROLLERS]


def server_ms(client: httpx.Client, path: str) -> float:
    """The server's own time for one request (its Server-Timing header)."""
    response = client.get(path)
    response.raise_for_status()
    return float(response.headers["server-timing"].partition(";dur=")[2])


def fill_with_copies(database_url: str, total: int) -> None:
    """Copies of the finished jobs up to `total` rows, each with its own id and time."""
    db = Database(database_url)
    with db.session() as s:
        tuned = s.query(Job).filter(Job.state == JobState.SUCCEEDED).all()
        columns = [c.key for c in Job.__table__.columns if c.key not in ("id", "idempotency_key")]
        for i in range(total - len(tuned)):
            source = tuned[i % len(tuned)]
            copy = Job(**{c: getattr(source, c) for c in columns})
            copy.id = str(uuid.uuid4())
            copy.created_at = source.created_at - dt.timedelta(seconds=i + 1)
            s.add(copy)
    db.dispose()


def dashboard_timings(data: Path, repeats: int = 30) -> dict[str, Any]:
    server = start_server(data, workers=2, GAINTUNE_MAX_QUEUED_JOBS="1000")
    try:
        with server.client() as client:
            ids = [client.post("/jobs", json=job).json()["id"] for job in TUNED]
            for job_id in ids:
                while client.get(f"/jobs/{job_id}").json()["state"] not in ("succeeded", "failed"):
                    time.sleep(0.2)
            fill_with_copies(f"sqlite:///{data / 'gaintune.sqlite'}", DASHBOARD_JOBS)
            listed = client.get("/jobs", params={"limit": DASHBOARD_JOBS})
            assert len(listed.json()["data"]) == DASHBOARD_JOBS
            shell = [server_ms(client, "/") for _ in range(repeats)]
            table = [server_ms(client, f"/jobs?limit={DASHBOARD_JOBS}") for _ in range(repeats)]
            one = [server_ms(client, f"/jobs/{ids[0]}") for _ in range(repeats)]
            first = server_ms(client, f"/jobs/{ids[0]}/responses")
            warm = [server_ms(client, f"/jobs/{job_id}/responses") for job_id in ids[1:]]
            cached = [server_ms(client, f"/jobs/{ids[0]}/responses") for _ in range(repeats)]
            responses_bytes = len(client.get(f"/jobs/{ids[0]}/responses").content)
    finally:
        server.stop()
    page = [a + b for a, b in zip(shell, table, strict=True)]
    return {
        "jobs": DASHBOARD_JOBS,
        "page_p50_ms": statistics.median(page),
        "page_p95_ms": percentile(page, 0.95),
        "shell_p50_ms": statistics.median(shell),
        "jobs_list_p50_ms": statistics.median(table),
        "jobs_list_bytes": len(listed.content),
        "one_job_p50_ms": statistics.median(one),
        "page_to_one_job_ratio": statistics.median(page) / statistics.median(one),
        "responses_first_ms": first,
        "responses_warm_ms": warm,
        "responses_cached_p50_ms": statistics.median(cached),
        "responses_bytes": responses_bytes,
    }


def print_dashboard(d: dict[str, Any]) -> None:
    print(
        f"dashboard, {d['jobs']} jobs: page p50 {d['page_p50_ms']:.1f} ms p95 "
        f"{d['page_p95_ms']:.1f} ms (shell {d['shell_p50_ms']:.1f} ms + GET /jobs?limit=200 "
        f"{d['jobs_list_p50_ms']:.1f} ms, {d['jobs_list_bytes'] / 1e3:.0f} kB; "
        f"{d['page_to_one_job_ratio']:.1f}x one job's read)"
    )
    warm = ", ".join(f"{t:.0f}" for t in d["responses_warm_ms"])
    print(
        f"responses of a job's best gains: first {d['responses_first_ms']:.0f} ms, warm "
        f"{warm} ms, cached p50 {d['responses_cached_p50_ms']:.1f} ms "
        f"({d['responses_bytes'] / 1e3:.0f} kB)"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--reads", type=int, default=400)
    parser.add_argument("--writes", type=int, default=60)
    parser.add_argument("--small-jobs", type=int, default=40)
    parser.add_argument("--dashboard-only", action="store_true", help="phase 6 alone")
    parser.add_argument("--hostile", action="store_true", help="the hostile-input phases alone")
    parser.add_argument("--rounds", type=int, default=hostile_load.ROUNDS, help="--hostile")
    parser.add_argument("--window", type=float, default=hostile_load.WINDOW_S, help="--hostile")
    args = parser.parse_args()
    if args.hostile:
        runs = hostile_load.hostile_runs(args.rounds, args.window)
        if args.json:
            print(json.dumps({"hostile": runs}, indent=2))
        else:
            for run in runs:
                hostile_load.print_hostile(run)
        return
    if args.dashboard_only:
        with tempfile.TemporaryDirectory() as data:
            dashboard = dashboard_timings(Path(data))
        if args.json:
            print(json.dumps({"dashboard": dashboard}, indent=2))
        else:
            print_dashboard(dashboard)
        return
    with tempfile.TemporaryDirectory() as data:
        # the service's own speed: the per-client limits far above what the load sends
        server = start_server(
            Path(data),
            workers=2,
            GAINTUNE_RATE_LIMIT_PER_MINUTE="1000000",
            GAINTUNE_MAX_QUEUED_JOBS="1000000",
        )
        try:
            with server.client() as client:
                probe = client.post("/jobs", json=SMALL_JOB).json()["id"]
                idle = load(server.url, probe, args.reads, args.writes)
                throughput = small_job_throughput(client, args.small_jobs)
                tuning_only = small_job_throughput(client, args.small_jobs, margins=False)
                long_ids = [
                    client.post("/jobs", json={**LONG_JOB, "seed": s}).json()["id"] for s in (1, 2)
                ]
                wait_running(client, long_ids)
                busy = load(server.url, probe, args.reads, args.writes)
                ramp = [read_rate(server.url, probe, n, 100) for n in (1, 2, 4, 8, 16)]
                for job_id in long_ids:
                    client.post(f"/jobs/{job_id}/cancel")
        finally:
            server.stop()
        refusals = refusal_cost(Path(data) / "limited", 200)
        dashboard = dashboard_timings(Path(data) / "dashboard")
    within = [r["rps"] for r in ramp if r["p95_ms"] < 50.0]
    row = {
        "idle": idle,
        "busy": busy,
        "jobs_per_minute": throughput,
        "jobs_per_minute_without_margins": tuning_only,
        "read_p95_ratio_busy_to_idle": busy["read_p95_ms"] / idle["read_p95_ms"],
        "read_ramp_busy": ramp,
        "max_read_rps_p95_under_50ms": max(within) if within else None,
        "rate_limited": refusals,
        "dashboard": dashboard,
    }
    if args.json:
        print(json.dumps(row, indent=2))
        return
    for name, r in (("baseline", idle), ("both workers tuning", busy)):
        print(
            f"{name:20s} GET /jobs/{{id}} p50 {r['read_p50_ms']:.1f} ms p95 "
            f"{r['read_p95_ms']:.1f} ms | POST /jobs p50 {r['write_p50_ms']:.1f} ms p95 "
            f"{r['write_p95_ms']:.1f} ms ({r['reads']:.0f} reads, {r['writes']:.0f} writes)"
        )
    print(
        f"read p95 busy/idle: {row['read_p95_ratio_busy_to_idle']:.2f}; small jobs: "
        f"{throughput:.0f} per minute ({tuning_only:.0f} without their margins)"
    )
    for r in ramp:
        print(
            f"both workers tuning, {r['clients']:>2.0f} clients: GET /jobs/{{id}} "
            f"{r['rps']:.0f} req/s, p95 {r['p95_ms']:.1f} ms"
        )
    best = row["max_read_rps_p95_under_50ms"]
    print(f"highest read rate with p95 under 50 ms: {f'{best:.0f} req/s' if best else 'none'}")
    print(
        f"429 path: p50 {refusals['refused_p50_ms']:.1f} ms "
        f"p95 {refusals['refused_p95_ms']:.1f} ms ({refusals['refused']:.0f} refusals; "
        f"reads above: p50 {idle['read_p50_ms']:.1f} ms)"
    )
    print_dashboard(dashboard)


if __name__ == "__main__":
    main()
