"""Per-client limits: a request rate (429 with Retry-After) and, on submission, a quota
of queued or running jobs (`api.routes.jobs`).

A client is its bearer token (a hash of it) or, without one, its address. The rate is a
token bucket per client in each API process: `rate_limit_per_minute` requests a minute,
bursts up to that many; with several API processes behind a balancer each keeps its own.
`/healthz` and `/metrics` are not limited (probes and scrapers poll them).
"""

from __future__ import annotations

import hashlib
import json
import math
import threading
import time
from collections.abc import Awaitable, Callable, MutableMapping
from typing import Any

Scope = MutableMapping[str, Any]
ASGIApp = Callable[..., Awaitable[None]]
UNLIMITED_PATHS = frozenset({"/healthz", "/metrics"})


def client_key(headers: dict[bytes, bytes], address: str | None) -> str:
    """'token:<sha256 prefix>' for a bearer token, else 'address:<host>'."""
    scheme, _, token = headers.get(b"authorization", b"").decode("latin-1").partition(" ")
    if scheme.lower() == "bearer" and token:
        return "token:" + hashlib.sha256(token.encode()).hexdigest()[:32]
    return f"address:{address or 'unknown'}"


class TokenBuckets:
    """`per_minute` requests a minute per key, refilled continuously."""

    def __init__(self, per_minute: int, clock: Callable[[], float] = time.monotonic) -> None:
        self.capacity, self.rate_per_s = float(per_minute), per_minute / 60.0
        self.clock = clock
        self.buckets: dict[str, tuple[float, float]] = {}  # key -> (tokens, at)
        self.lock = threading.Lock()

    def take(self, key: str) -> float:
        """0 if a request may go now, else the seconds until it may."""
        now = self.clock()
        with self.lock:
            tokens, at = self.buckets.get(key, (self.capacity, now))
            tokens = min(self.capacity, tokens + (now - at) * self.rate_per_s)
            if tokens >= 1.0:
                self.buckets[key] = (tokens - 1.0, now)
                return 0.0
            self.buckets[key] = (tokens, now)
            return (1.0 - tokens) / self.rate_per_s


def too_many(detail: str, retry_after_s: float) -> tuple[int, list[tuple[bytes, bytes]], bytes]:
    """Status, headers and body of a 429 (Retry-After in whole seconds, at least 1)."""
    body = json.dumps({"detail": detail}).encode()
    headers = [
        (b"content-type", b"application/json"),
        (b"retry-after", str(max(1, math.ceil(retry_after_s))).encode()),
        (b"content-length", str(len(body)).encode()),
    ]
    return 429, headers, body


class RateLimit:
    def __init__(self, app: ASGIApp, per_minute: int) -> None:
        self.app, self.per_minute = app, per_minute
        self.buckets = TokenBuckets(per_minute)

    async def __call__(self, scope: Scope, receive: Any, send: Any) -> None:
        if scope["type"] != "http" or scope["path"] in UNLIMITED_PATHS:
            await self.app(scope, receive, send)
            return
        address = (scope.get("client") or (None,))[0]
        key = client_key(dict(scope.get("headers") or []), address)
        wait_s = self.buckets.take(key)
        if wait_s == 0.0:
            await self.app(scope, receive, send)
            return
        status, headers, body = too_many(
            f"rate limit: {self.per_minute} requests a minute for this client", wait_s
        )
        await send({"type": "http.response.start", "status": status, "headers": headers})
        await send({"type": "http.response.body", "body": body})
