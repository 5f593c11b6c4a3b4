"""The FastAPI application: routers, body size cap, middleware (the error translation is
`api.error_handlers`).

Every error a client can cause becomes a 4xx whose `detail` names the field; the
routes are plain `def` functions, so FastAPI runs them in its thread pool and the event
loop never waits on the database. CPU work happens only in the worker processes.
"""

from __future__ import annotations

import contextlib
from collections.abc import Awaitable, Callable, MutableMapping
from typing import Any

from fastapi import FastAPI, status
from fastapi.responses import JSONResponse
from prometheus_client import Histogram

from gaintune.api import dashboard, docs
from gaintune.api.db import Database
from gaintune.api.error_handlers import add_exception_handlers
from gaintune.api.headers import SecurityHeaders
from gaintune.api.limits import RateLimit
from gaintune.api.observability import RequestContext, make_registry
from gaintune.api.robots import RobotStore
from gaintune.api.routes import catalogue, health, jobs, robots
from gaintune.api.settings import Settings
from gaintune.api.step_responses import ResponseCache
from gaintune.api.store import JobStore

Scope = MutableMapping[str, Any]
Message = MutableMapping[str, Any]
Receive = Callable[[], Awaitable[Message]]
Send = Callable[[Message], Awaitable[None]]
ASGIApp = Callable[[Scope, Receive, Send], Awaitable[None]]


class BodyTooLargeError(Exception):
    pass


class BodySizeLimit:
    """Refuse request bodies above `limit` bytes with 413, declared or streamed; the
    paths in `by_path` (a URDF upload) have their own limit."""

    def __init__(self, app: ASGIApp, limit: int, by_path: dict[str, int] | None = None) -> None:
        self.app, self.limit, self.by_path = app, limit, by_path or {}

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        limit = self.by_path.get(scope.get("path", ""), self.limit)
        declared = dict(scope.get("headers") or []).get(b"content-length")
        if declared is not None and declared.isdigit() and int(declared) > limit:
            await self._refuse(send, limit)
            return
        seen = 0
        exceeded = started = False

        async def counting_receive() -> Message:
            nonlocal seen, exceeded
            message = await receive()
            seen += len(message.get("body", b""))
            if seen > limit:
                exceeded = True
                raise BodyTooLargeError
            return message

        async def guarded_send(message: Message) -> None:
            # the app turns a failed body read into its own 400: the 413 is sent instead
            nonlocal started
            if not exceeded:
                started = True
                await send(message)

        with contextlib.suppress(BodyTooLargeError):  # the app may let it through
            await self.app(scope, counting_receive, guarded_send)
        if exceeded and not started:
            await self._refuse(send, limit)

    async def _refuse(self, send: Send, limit: int) -> None:
        response = JSONResponse(
            {"detail": f"body: request body above {limit} bytes"},
            status_code=status.HTTP_413_CONTENT_TOO_LARGE,
        )
        await response({"type": "http"}, _no_receive, send)


async def _no_receive() -> Message:
    return {"type": "http.disconnect"}


def create_app(
    settings: Settings | None = None,
    *,
    worker_restarts: Callable[[], int] | None = None,
) -> FastAPI:
    """The app on a database whose schema is current (`gaintune db upgrade`, which
    `gaintune serve` runs at its start); `worker_restarts` reports the supervisor's
    replaced workers in /metrics."""
    settings = settings or Settings()
    app = FastAPI(
        title="gaintune",
        version=_version(),
        description="Controller-gain tuning jobs for robot manipulators.",
        docs_url=None,  # served from the package's files instead of a CDN (`api.docs`)
        redoc_url=None,
    )
    app.state.settings = settings
    app.state.db = Database(settings.database_url)
    app.state.store = JobStore(app.state.db)
    app.state.robots = RobotStore(app.state.db, settings.robots_dir)
    app.state.responses = ResponseCache()
    app.state.metrics, latency = make_registry(app.state.store, worker_restarts)
    app.include_router(jobs.router)
    app.include_router(catalogue.router)
    app.include_router(robots.router)
    app.include_router(health.router)
    dashboard.mount(app)
    docs.mount(app)
    add_exception_handlers(app)
    _add_middleware(app, settings, latency)
    return app


def _add_middleware(app: FastAPI, settings: Settings, latency: Histogram) -> None:
    """The body size cap, the rate limit, the security headers and the request context,
    added innermost first."""
    app.add_middleware(
        BodySizeLimit,
        limit=settings.max_body_bytes,
        by_path={"/robots": settings.max_urdf_bytes},
    )
    app.add_middleware(RateLimit, per_minute=settings.rate_limit_per_minute)
    app.add_middleware(SecurityHeaders)  # on every answer, a 413 and a 429 too
    app.add_middleware(RequestContext, latency=latency)  # outermost: sees every answer


def _version() -> str:
    from gaintune.tuner.best_gains import package_version

    return package_version()
