"""Operations: Prometheus metrics and structured logs with request and job ids.

- `GET /metrics` (prometheus-client's text format): request latency by method, route
  and status (measured here); jobs by state, the queue wait (created -> started) and
  the time per iteration of the jobs in the database, read at each scrape, so every API
  process and every worker agree; the worker processes the supervisor restarted.
- Logs: one JSON object a line (`JsonLogFormatter`) with the request id of the request
  being served (`X-Request-ID`, taken from the client or made here, and sent back) and
  the job id where a worker logs about a job (`extra={"job_id": ...}`).
"""

from __future__ import annotations

import contextvars
import json
import logging
import re
import time
import uuid
from collections.abc import Callable, Iterator, MutableMapping, Sequence
from typing import Any

from prometheus_client import CollectorRegistry, Histogram
from prometheus_client.core import (
    CounterMetricFamily,
    GaugeMetricFamily,
    HistogramMetricFamily,
    Metric,
)

from gaintune.api.store import JobStore
from gaintune.sim.compiling import KERNEL_LOGGER

request_id: contextvars.ContextVar[str | None] = contextvars.ContextVar("request_id", default=None)
REQUEST_ID = re.compile(r"^[A-Za-z0-9._:-]{1,128}$")
WAIT_BUCKETS_S = (0.1, 0.5, 1.0, 5.0, 15.0, 60.0, 300.0, 1800.0, 7200.0)
ITERATION_BUCKETS_S = (0.01, 0.05, 0.1, 0.5, 1.0, 5.0, 30.0, 120.0)
log = logging.getLogger("gaintune.api")

Scope = MutableMapping[str, Any]
ASGIApp = Callable[..., Any]


class JsonLogFormatter(logging.Formatter):
    """One JSON object a line: time, level, logger, message, request and job ids."""

    def format(self, record: logging.LogRecord) -> str:
        entry: dict[str, Any] = {
            "time": self.formatTime(record, "%Y-%m-%dT%H:%M:%S"),
            "level": record.levelname.lower(),
            "logger": record.name,
            "message": record.getMessage(),
        }
        current = request_id.get()
        if current:
            entry["request_id"] = current
        for key in ("job_id", "worker", "method", "path", "status", "duration_ms"):
            value = getattr(record, key, None)
            if value is not None:
                entry[key] = value
        if record.exc_info:
            entry["error"] = self.formatException(record.exc_info)
        return json.dumps(entry, default=str)


def configure_logging(level: int = logging.INFO) -> None:
    """JSON lines on stderr for the server and its workers."""
    handler = logging.StreamHandler()
    handler.setFormatter(JsonLogFormatter())
    root = logging.getLogger()
    root.handlers[:] = [handler]
    root.setLevel(level)
    kernels = logging.getLogger(KERNEL_LOGGER)  # compiles: into the log, not on the console
    kernels.handlers.clear()
    kernels.propagate = True


def _histogram(
    name: str, documentation: str, values: Sequence[float], buckets: tuple[float, ...]
) -> HistogramMetricFamily:
    counts = [sum(1 for v in values if v <= bound) for bound in buckets]
    return HistogramMetricFamily(
        name,
        documentation,
        buckets=[
            *((str(b), c) for b, c in zip(buckets, counts, strict=True)),
            ("+Inf", len(values)),
        ],
        sum_value=float(sum(values)),
    )


class JobCollector:
    """Job figures read from the database at each scrape."""

    def __init__(self, store: JobStore, worker_restarts: Callable[[], int] | None) -> None:
        self.store, self.worker_restarts = store, worker_restarts

    def collect(self) -> Iterator[Metric]:
        states = GaugeMetricFamily("gaintune_jobs", "Jobs in the database", labels=["state"])
        for state, count in self.store.counts().items():
            states.add_metric([state], count)
        yield states
        waits, per_iteration = self.store.timings()
        yield _histogram(
            "gaintune_queue_wait_seconds",
            "From submission to a worker's first claim",
            waits,
            WAIT_BUCKETS_S,
        )
        yield _histogram(
            "gaintune_iteration_seconds",
            "Wall time per iteration of finished jobs",
            per_iteration,
            ITERATION_BUCKETS_S,
        )
        if self.worker_restarts is not None:
            restarts = CounterMetricFamily(
                "gaintune_worker_restarts", "Worker processes the supervisor replaced"
            )
            restarts.add_metric([], self.worker_restarts())
            yield restarts


def make_registry(
    store: JobStore, worker_restarts: Callable[[], int] | None = None
) -> tuple[CollectorRegistry, Histogram]:
    """A registry of its own per app (tests build many apps in one process)."""
    registry = CollectorRegistry()
    registry.register(JobCollector(store, worker_restarts))
    latency = Histogram(
        "gaintune_request_seconds",
        "HTTP request latency",
        ["method", "route", "status"],
        registry=registry,
    )
    return registry, latency


class RequestContext:
    """Request id in and out (`X-Request-ID`), latency observed (and sent back as
    `Server-Timing: app;dur=<ms>`), one log line a request."""

    def __init__(self, app: ASGIApp, latency: Histogram) -> None:
        self.app, self.latency = app, latency

    async def __call__(self, scope: Scope, receive: Any, send: Any) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        given = dict(scope.get("headers") or []).get(b"x-request-id", b"").decode("latin-1")
        current = given if REQUEST_ID.match(given) else uuid.uuid4().hex
        token = request_id.set(current)
        status = [500]

        async def send_with_id(message: MutableMapping[str, Any]) -> None:
            if message["type"] == "http.response.start":
                status[0] = message["status"]
                # the time to the answer's headers (all of it but the body's bytes), so a
                # client or a benchmark can tell the server's time from the network's
                took_ms = 1000 * (time.perf_counter() - start)
                message["headers"] = [
                    *message.get("headers", []),
                    (b"x-request-id", current.encode()),
                    (b"server-timing", f"app;dur={took_ms:.2f}".encode()),
                ]
            await send(message)

        start = time.perf_counter()
        try:
            await self.app(scope, receive, send_with_id)
        finally:
            elapsed = time.perf_counter() - start
            route = getattr(scope.get("route"), "path", None) or "unmatched"
            self.latency.labels(scope["method"], route, str(status[0])).observe(elapsed)
            log.info(
                "request",
                extra={
                    "method": scope["method"],
                    "path": scope["path"],
                    "status": status[0],
                    "duration_ms": round(1000 * elapsed, 2),
                },
            )
            request_id.reset(token)
