"""Per-client limits: a request rate (429 with Retry-After) and, on submission, quotas
of queued or running jobs and of uploaded robots (`api.store`, `api.robots`).

The rate is keyed on the client's address (an IPv6 address by its /64), before any
authentication: a header the client chooses (a fresh fake token per request) cannot
buy a fresh bucket. It is a token bucket per address in each API process:
`rate_limit_per_minute` requests a minute, bursts up to that many; with several API
processes behind a balancer each keeps its own. A bucket left alone for a minute is
full again and is evicted; past MAX_BUCKETS addresses at once, new ones share one
bucket. `/healthz` and `/metrics` are not limited (probes and scrapers poll them).

Quotas are per client: the bearer token once it is checked (every holder of the
service's token is one client), else the address.
"""

from __future__ import annotations

import hashlib
import hmac
import ipaddress
import json
import math
import threading
import time
from collections.abc import Awaitable, Callable, MutableMapping
from typing import Any

from fastapi import Request

Scope = MutableMapping[str, Any]
ASGIApp = Callable[..., Awaitable[None]]
UNLIMITED_PATHS = frozenset({"/healthz", "/metrics"})
MAX_BUCKETS = 65_536
OVERFLOW = "overflow"


def address_key(address: str | None) -> str:
    """'address:<host>', an IPv6 address by its /64 (one host holds a whole /64)."""
    if address is None:
        return "address:unknown"
    try:
        ip = ipaddress.ip_address(address)
    except ValueError:
        return f"address:{address[:64]}"
    if isinstance(ip, ipaddress.IPv6Address):
        if ip.ipv4_mapped is not None:
            return f"address:{ip.ipv4_mapped}"
        return f"address:{ipaddress.ip_network(f'{ip}/64', strict=False)}"
    return f"address:{ip}"


def client_of(request: Request) -> str:
    """The quota's client: 'token:<sha256 prefix>' when the service has a token and the
    request carries it (the route's dependency checked it), else the address."""
    token = request.app.state.settings.api_token
    scheme, _, given = request.headers.get("authorization", "").partition(" ")
    if token and scheme.lower() == "bearer" and hmac.compare_digest(given.encode(), token.encode()):
        return "token:" + hashlib.sha256(token.encode()).hexdigest()[:32]
    return address_key(request.client.host if request.client else None)


class TokenBuckets:
    """`per_minute` requests a minute per key, refilled continuously; a bucket idle for
    the time it takes to refill is dropped (it would be full: the same as none)."""

    def __init__(
        self,
        per_minute: int,
        clock: Callable[[], float] = time.monotonic,
        max_buckets: int = MAX_BUCKETS,
    ) -> None:
        self.capacity, self.rate_per_s = float(per_minute), per_minute / 60.0
        self.refill_s = self.capacity / self.rate_per_s
        self.clock, self.max_buckets = clock, max_buckets
        self.buckets: dict[str, tuple[float, float]] = {}  # key -> (tokens, at)
        self.swept_at = clock()
        self.lock = threading.Lock()

    def take(self, key: str) -> float:
        """0 if a request may go now, else the seconds until it may."""
        now = self.clock()
        with self.lock:
            since = now - self.swept_at
            full = len(self.buckets) >= self.max_buckets
            if since >= self.refill_s or (full and since >= 1.0):  # at most once a second
                self._evict(now)
            if key not in self.buckets and len(self.buckets) >= self.max_buckets:
                key = OVERFLOW
            tokens, at = self.buckets.get(key, (self.capacity, now))
            tokens = min(self.capacity, tokens + (now - at) * self.rate_per_s)
            if tokens >= 1.0:
                self.buckets[key] = (tokens - 1.0, now)
                return 0.0
            self.buckets[key] = (tokens, now)
            return (1.0 - tokens) / self.rate_per_s

    def _evict(self, now: float) -> None:
        """Drop the buckets full again by now (one pass, amortised over a refill time)."""
        self.buckets = {k: v for k, v in self.buckets.items() if now - v[1] < self.refill_s}
        self.swept_at = now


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
        wait_s = self.buckets.take(address_key((scope.get("client") or (None,))[0]))
        if wait_s == 0.0:
            await self.app(scope, receive, send)
            return
        status, headers, body = too_many(
            f"rate limit: {self.per_minute} requests a minute from this address", wait_s
        )
        await send({"type": "http.response.start", "status": status, "headers": headers})
        await send({"type": "http.response.body", "body": body})
