"""A benign client's read latency and the API's memory under a stream of hostile requests
(issue 22's goal), run by `python -m benchmarks.service_load --hostile [--json]`.

Each run starts a `gaintune serve` without workers and a benign client, from its own
address, reading GET /jobs/{id} at a steady pace (BENIGN_INTERVAL_S: under the default
rate limit, so its own reads are never refused). It alternates idle windows (nothing
else sent) and loaded windows (HOSTILE_CLIENTS processes sending `stream` requests
without pause: the hostile ones of `hostile_requests`, each with a fresh fake token, or
harmless GET /controllers for comparison), ROUNDS pairs of WINDOW_S seconds each, and
compares the p95 of all loaded reads with that of all idle reads. Alternating is what
makes the ratio robust on a shared machine: a slow spell of someone else's work falls
on both sides instead of on one phase.

The stream's clients are separate processes at a lower CPU priority (ATTACKER_NICE), as
an attacker's own machine would be: in the benign client's process they held its GIL,
and their Python work (building and sending 2 MB bodies) was measured as the server's
slowness; niced they still saturate the server whenever it is free, since it waits for
them. Under the default limit the stream's first burst (the bucket's 600 requests) is
spent before the first round; each idle window then refills a few seconds' worth, spent
at the start of the next loaded window.

Goals: the benign read's p95 within 2x of idle under the default limit, the API
process's RSS (sampled every 20 ms) never above idle + 200 MB.
"""

from __future__ import annotations

import multiprocessing
import os
import statistics
import tempfile
import threading
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass
from multiprocessing.synchronize import Event
from pathlib import Path
from typing import Any

import httpx

from gaintune.api.settings import Settings
from tests.server import ServerProcess, start_server

HOSTILE_CLIENTS = 2
ATTACKER_NICE = 10  # the stream's processes: what the workers get (`worker_nice`)
BENIGN_ADDRESS = "127.0.0.2"  # the benign client's own address (the stream's is 127.0.0.1)
BENIGN_INTERVAL_S = 0.11  # 9 reads a second: under the default 600 a minute
ROUNDS = 20
WINDOW_S = 3.0  # short windows: a slow spell of other work falls on both sides
SETTLE_S = 0.25  # after a switch, the requests in flight finish before reads count
RSS_SAMPLE_S = 0.02
RUNS = (("hostile", True), ("hostile", False), ("benign", False))  # (stream, limited)
SMALL_JOB = {
    "controller": "pid",
    "scenarios": [{"name": "small", "duration_s": 0.5, "reference": {"kind": "step"}}],
    "iterations": 2,
    "particles": 8,
}
Request = tuple[str, str, dict[str, Any]]


def percentile(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, round(q * (len(ordered) - 1)))]


def hostile_requests() -> list[Request]:
    """(method, path, httpx arguments) of each hostile request the stream cycles through."""
    step = {"name": "s", "duration_s": 0.3, "reference": {"kind": "step"}}
    job = {"controller": "pid", "scenarios": [step], "iterations": 2, "particles": 4}
    links = "".join(f'<link name="l{i}"/>' for i in range(20_000))
    joints = "".join(
        f'<joint name="j{i}" type="fixed"><parent link="l{i - 1}"/><child link="l{i}"/></joint>'
        for i in range(1, 20_000)
    )
    urdf = {
        "content": f'<robot name="r">{links}{joints}</robot>'.encode(),
        "headers": {"content-type": "application/xml"},
    }
    nested: Any = 0
    for _ in range(30):
        nested = {"x": [nested]}

    def scenario(**fields: Any) -> dict[str, Any]:
        return {"json": {**job, "scenarios": [{**step, **fields}]}}

    return [
        ("POST", "/jobs", scenario(vary={f"noise.f{i}": [0, 1] for i in range(64)})),
        ("POST", "/jobs", scenario(vary={"robot.urdf": ["/dev/zero"]})),
        ("POST", "/jobs", scenario(vary={"robot": [{"urdf": "/etc/passwd"}]})),
        ("POST", "/robots", urdf),
        ("POST", "/jobs", {"json": {"controller": "pid", "study": "a/" * 125_000}}),
        ("POST", "/jobs", {"json": {"controller": "pid", "study": "examples/quick\x00"}}),
        ("POST", "/jobs", scenario(name="n\x00")),
        ("POST", "/jobs", scenario(payload=nested)),
        ("POST", "/jobs", {"chunked": True, "headers": {"content-type": "application/json"}}),
        ("POST", "/jobs", {"json": {**job, "particles": 10_000, "iterations": 100_000}}),
        ("GET", "/jobs", {"params": {"offset": 2**63}}),
    ]


def harmless_requests() -> list[Request]:
    return [("GET", "/controllers", {})]


def send(client: httpx.Client, requests: list[Request], i: int) -> httpx.Response:
    """The i-th request of the stream, with a fresh fake token; a `chunked` one streams a
    body over the size limit without a Content-Length."""
    method, path, kwargs = requests[i % len(requests)]
    args = {k: v for k, v in kwargs.items() if k != "chunked"}
    if kwargs.get("chunked"):
        args["content"] = iter([b" " * 65536] * 5)
    args["headers"] = {**args.get("headers", {}), "Authorization": f"Bearer fake-{i}"}
    return client.request(method, path, **args)


def attack(url: str, stream: str, k: int, go: Event, stop: Event, out: Any) -> None:
    """One stream client (a child process): says it is ready on `out`, then while `go`
    is set sends without pause; at `stop`, puts its answers' status counts on `out`."""
    os.nice(ATTACKER_NICE)
    requests = hostile_requests() if stream == "hostile" else harmless_requests()
    statuses: Counter[int] = Counter()
    with httpx.Client(base_url=url, timeout=60) as client:
        out.put("ready")
        i = k
        while not stop.is_set():
            if not go.wait(0.05):
                continue
            statuses[send(client, requests, i).status_code] += 1
            i += HOSTILE_CLIENTS
    out.put(dict(statuses))


def rss_mb(pid: int) -> float:
    status = Path(f"/proc/{pid}/status").read_text()
    return int(next(li for li in status.splitlines() if li.startswith("VmRSS:")).split()[1]) / 1024


class Stream:
    """HOSTILE_CLIENTS processes running `attack` while `go` is set; at exit they stop
    and `statuses` counts their answers."""

    def __init__(self, url: str, stream: str) -> None:
        context = multiprocessing.get_context("spawn")  # no copy of this process's threads
        self.go, self._stop, self._out = context.Event(), context.Event(), context.Queue()
        self.statuses: Counter[int] = Counter()
        self._clients = [
            context.Process(target=attack, args=(url, stream, k, self.go, self._stop, self._out))
            for k in range(HOSTILE_CLIENTS)
        ]

    def __enter__(self) -> Stream:
        """Once every client is ready: their start (imports, building the requests) is
        CPU the first windows must not see."""
        for client in self._clients:
            client.start()
        for _ in self._clients:
            assert self._out.get(timeout=120) == "ready"
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        for _ in self._clients:
            self.statuses.update(self._out.get(timeout=120))
        for client in self._clients:
            client.join(30)


class RssPeak:
    """The API process's peak RSS, sampled every RSS_SAMPLE_S by a thread until `stop`."""

    def __init__(self, pid: int) -> None:
        self.pid, self.peak_mb = pid, rss_mb(pid)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True, name="rss")

    def __enter__(self) -> RssPeak:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join()

    def _run(self) -> None:
        while not self._stop.wait(RSS_SAMPLE_S):
            self.peak_mb = max(self.peak_mb, rss_mb(self.pid))


def paced_reads(client: httpx.Client, path: str, seconds: float) -> list[float]:
    """GET `path` every BENIGN_INTERVAL_S for `seconds` (after SETTLE_S): each read's ms.
    Paced, so the benign client sends as much whatever the server's speed."""
    time.sleep(SETTLE_S)
    samples: list[float] = []
    next_at = time.monotonic()
    end = next_at + seconds - SETTLE_S
    while next_at < end:
        time.sleep(max(0.0, next_at - time.monotonic()))
        start = time.perf_counter()
        client.get(path).raise_for_status()
        samples.append((time.perf_counter() - start) * 1000.0)
        next_at = max(next_at + BENIGN_INTERVAL_S, time.monotonic())
    return samples


@dataclass
class Windows:
    """The benign reads of each idle and each loaded window, in order."""

    idle: list[list[float]]
    loaded: list[list[float]]

    def ratio(self, q: float = 0.95) -> float:
        """The loaded reads' `q` quantile over the idle reads' (all windows pooled)."""
        idle = [t for w in self.idle for t in w]
        loaded = [t for w in self.loaded for t in w]
        return percentile(loaded, q) / percentile(idle, q)

    def summary(self) -> dict[str, Any]:
        idle = [t for w in self.idle for t in w]
        loaded = [t for w in self.loaded for t in w]
        half = len(self.idle) // 2
        halves = [Windows(self.idle[:half], self.loaded[:half]).ratio()]
        halves.append(Windows(self.idle[half:], self.loaded[half:]).ratio())
        return {
            "idle_reads": len(idle),
            "loaded_reads": len(loaded),
            "idle_read_p50_ms": statistics.median(idle),
            "idle_read_p95_ms": percentile(idle, 0.95),
            "loaded_read_p50_ms": statistics.median(loaded),
            "loaded_read_p95_ms": percentile(loaded, 0.95),
            "read_p95_ratio_loaded_to_idle": self.ratio(),
            # the median's ratio: less moved by other work's slow spells than the tail's
            "read_p50_ratio_loaded_to_idle": self.ratio(0.5),
            # the ratio of each half of the rounds alone: how far two shorter runs differ
            "read_p95_ratio_halves": halves,
        }


def alternate(
    read: Callable[[float], list[float]], go: Event, rounds: int, window_s: float
) -> Windows:
    """`rounds` pairs of an idle window then a loaded one (`go` set), `read` in each."""
    windows = Windows([], [])
    for _ in range(rounds):
        go.clear()
        windows.idle.append(read(window_s))
        go.set()
        windows.loaded.append(read(window_s))
    go.clear()
    return windows


def spend_burst(client: httpx.Client, requests: list[Request]) -> None:
    """Send the stream's requests from its address until the rate limit refuses one:
    its bucket's burst spent (each kind warmed once on the way: first imports, parses)."""
    i = 0
    while send(client, requests, i).status_code != 429 or i < len(requests):
        i += 1


def hostile_run(
    data: Path, stream: str, limited: bool, rounds: int = ROUNDS, window_s: float = WINDOW_S
) -> dict[str, Any]:
    """One run: a server (its default rate limit, or lifted with `limited` False), the
    benign client's alternating windows, the stream's answers and the API's RSS."""
    default_rate = Settings.model_fields["rate_limit_per_minute"].default
    server = start_server(
        data,
        workers=0,
        GAINTUNE_MAX_QUEUED_JOBS="1000000",
        GAINTUNE_RATE_LIMIT_PER_MINUTE=str(default_rate if limited else 1_000_000),
    )
    try:
        return measure(server, stream, limited, rounds, window_s)
    finally:
        server.stop()


def measure(
    server: ServerProcess, stream: str, limited: bool, rounds: int, window_s: float
) -> dict[str, Any]:
    requests = hostile_requests() if stream == "hostile" else harmless_requests()
    transport = httpx.HTTPTransport(local_address=BENIGN_ADDRESS)
    with httpx.Client(base_url=server.url, timeout=30, transport=transport) as benign:
        path = f"/jobs/{benign.post('/jobs', json=SMALL_JOB).json()['id']}"
        with httpx.Client(base_url=server.url, timeout=60) as warm:
            if limited:
                spend_burst(warm, requests)
            else:
                for i in range(len(requests)):  # warm: first imports, first parses
                    send(warm, requests, i)
        paced_reads(benign, path, 2.0)  # the benign connection and its route warm
        idle_rss = rss_mb(server.process.pid)
        with Stream(server.url, stream) as sender, RssPeak(server.process.pid) as rss:
            windows = alternate(lambda s: paced_reads(benign, path, s), sender.go, rounds, window_s)
        alive = benign.get("/healthz").status_code == 200
    statuses = sender.statuses
    summary = windows.summary()
    sent = sum(statuses.values())
    return {
        "stream": stream,
        "rate_limit": "default" if limited else "lifted",
        "rounds": rounds,
        "window_s": window_s,
        **summary,
        "stream_requests": sent,
        "stream_requests_per_s": sent / (rounds * window_s),
        "stream_statuses": dict(sorted(statuses.items())),
        "idle_rss_mb": idle_rss,
        "peak_rss_mb": rss.peak_mb,
        "rss_growth_mb": rss.peak_mb - idle_rss,
        "healthy_after": alive,
        "within_goals": summary["read_p95_ratio_loaded_to_idle"] <= 2.0
        and rss.peak_mb <= idle_rss + 200
        and alive,
    }


def hostile_runs(rounds: int = ROUNDS, window_s: float = WINDOW_S) -> list[dict[str, Any]]:
    """Each of RUNS on a fresh data directory."""
    runs = []
    for stream, limited in RUNS:
        with tempfile.TemporaryDirectory() as data:
            runs.append(hostile_run(Path(data), stream, limited, rounds, window_s))
    return runs


def print_hostile(h: dict[str, Any]) -> None:
    halves = " and ".join(f"{r:.2f}x" for r in h["read_p95_ratio_halves"])
    print(
        f"{h['stream']} stream, rate limit {h['rate_limit']}: benign GET /jobs/{{id}} idle "
        f"p50 {h['idle_read_p50_ms']:.1f} ms p95 {h['idle_read_p95_ms']:.1f} ms | loaded "
        f"p50 {h['loaded_read_p50_ms']:.1f} ms p95 {h['loaded_read_p95_ms']:.1f} ms: "
        f"{h['read_p95_ratio_loaded_to_idle']:.2f}x (goal 2x; p50 "
        f"{h['read_p50_ratio_loaded_to_idle']:.2f}x; {h['idle_reads']} + "
        f"{h['loaded_reads']} reads in {h['rounds']} rounds of {h['window_s']:g} s, "
        f"its halves {halves})"
    )
    print(
        f"  stream: {h['stream_requests']} requests ({h['stream_requests_per_s']:.0f}/s "
        f"loaded), answers {h['stream_statuses']}; API RSS idle {h['idle_rss_mb']:.0f} MB, "
        f"peak {h['peak_rss_mb']:.0f} MB (+{h['rss_growth_mb']:.0f} MB; goal +200 MB); "
        f"within goals: {h['within_goals']}"
    )
