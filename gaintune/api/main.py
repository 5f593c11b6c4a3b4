"""The FastAPI application: routers, error translation, body size cap.

Every error a client can cause becomes a 4xx whose `detail` names the field; the
routes are plain `def` functions, so FastAPI runs them in its thread pool and the event
loop never waits on the database. CPU work happens only in the worker processes.
"""

from __future__ import annotations

import contextlib
from collections.abc import Awaitable, Callable, MutableMapping
from typing import Any

from fastapi import FastAPI, Request, status
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse

from gaintune.api import dashboard, docs
from gaintune.api.db import Database, StorageError
from gaintune.api.headers import SecurityHeaders
from gaintune.api.limits import RateLimit
from gaintune.api.observability import RequestContext, make_registry
from gaintune.api.robots import RobotInUseError, RobotNotFoundError, RobotQuotaError, RobotStore
from gaintune.api.routes import catalogue, health, jobs, robots
from gaintune.api.settings import Settings
from gaintune.api.step_responses import ResponseCache
from gaintune.api.store import (
    AmbiguousJobIdError,
    IdempotencyConflictError,
    JobNotFoundError,
    JobStateError,
    JobStore,
    QuotaExceededError,
)
from gaintune.sim.errors import InputError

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

    @app.exception_handler(RequestValidationError)
    async def request_error(request: Request, exc: RequestValidationError) -> JSONResponse:
        # Not FastAPI's default: that echoes the input, and a NaN in it cannot be JSON.
        detail = [
            {
                "field": ".".join(str(p) for p in e["loc"] if p != "body") or "body",
                "msg": e["msg"],
                "type": e["type"],
            }
            for e in exc.errors()
        ]
        return JSONResponse({"detail": detail}, status_code=status.HTTP_422_UNPROCESSABLE_CONTENT)

    @app.exception_handler(InputError)
    async def input_error(request: Request, exc: InputError) -> JSONResponse:
        return JSONResponse({"detail": str(exc)}, status_code=status.HTTP_422_UNPROCESSABLE_CONTENT)

    # the store's refusals, translated here once for every route
    @app.exception_handler(JobNotFoundError)
    async def not_found(request: Request, exc: JobNotFoundError) -> JSONResponse:
        return JSONResponse({"detail": f"job_id: {exc}"}, status_code=status.HTTP_404_NOT_FOUND)

    @app.exception_handler(AmbiguousJobIdError)
    async def ambiguous(request: Request, exc: AmbiguousJobIdError) -> JSONResponse:
        return JSONResponse({"detail": str(exc)}, status_code=status.HTTP_400_BAD_REQUEST)

    @app.exception_handler(RobotNotFoundError)
    async def robot_not_found(request: Request, exc: RobotNotFoundError) -> JSONResponse:
        return JSONResponse({"detail": f"robot_id: {exc}"}, status_code=status.HTTP_404_NOT_FOUND)

    @app.exception_handler(JobStateError)
    async def wrong_state(request: Request, exc: JobStateError) -> JSONResponse:
        return JSONResponse({"detail": str(exc)}, status_code=status.HTTP_409_CONFLICT)

    @app.exception_handler(IdempotencyConflictError)
    async def key_reused(request: Request, exc: IdempotencyConflictError) -> JSONResponse:
        return JSONResponse({"detail": str(exc)}, status_code=status.HTTP_409_CONFLICT)

    @app.exception_handler(RobotInUseError)
    async def robot_in_use(request: Request, exc: RobotInUseError) -> JSONResponse:
        return JSONResponse({"detail": str(exc)}, status_code=status.HTTP_409_CONFLICT)

    @app.exception_handler(QuotaExceededError)
    @app.exception_handler(RobotQuotaError)
    async def over_quota(request: Request, exc: Exception) -> JSONResponse:
        return JSONResponse(
            {"detail": str(exc)},
            status_code=status.HTTP_429_TOO_MANY_REQUESTS,
            headers={"Retry-After": "30"},
        )

    @app.exception_handler(StorageError)
    async def storage_error(request: Request, exc: StorageError) -> JSONResponse:
        return JSONResponse(
            {"detail": "the database is unavailable; try again"},
            status_code=status.HTTP_503_SERVICE_UNAVAILABLE,
        )

    app.add_middleware(
        BodySizeLimit,
        limit=settings.max_body_bytes,
        by_path={"/robots": settings.max_urdf_bytes},
    )
    app.add_middleware(RateLimit, per_minute=settings.rate_limit_per_minute)
    app.add_middleware(SecurityHeaders)  # on every answer, a 413 and a 429 too
    app.add_middleware(RequestContext, latency=latency)  # outermost: sees every answer
    return app


def _version() -> str:
    from gaintune.tuner.best_gains import package_version

    return package_version()
