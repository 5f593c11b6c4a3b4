"""Exception handlers: every error a client can cause becomes a 4xx (or a 503 for the
database) whose `detail` names the field; the store's refusals are translated here once
for every route."""

from __future__ import annotations

from fastapi import FastAPI, Request, status
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse

from gaintune.api.db import StorageError
from gaintune.api.robots import RobotInUseError, RobotNotFoundError, RobotQuotaError
from gaintune.api.store import (
    AmbiguousJobIdError,
    IdempotencyConflictError,
    JobNotFoundError,
    JobStateError,
    QuotaExceededError,
)
from gaintune.sim.errors import InputError


def add_exception_handlers(app: FastAPI) -> None:
    """Register the handlers on `app`."""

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
