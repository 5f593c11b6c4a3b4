"""Exception handlers: every error a client can cause becomes a 4xx (or a 503 for the
database) whose `detail` names the field; the store's refusals are translated here once
for every route."""

from __future__ import annotations

from collections.abc import Awaitable, Callable

from fastapi import FastAPI, Request, status
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse, Response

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

# each refusal of the request or the store: its status, and the field its message names
# when the message itself does not (a missing id says only the id)
REFUSALS: dict[type[Exception], tuple[int, str]] = {
    InputError: (status.HTTP_422_UNPROCESSABLE_CONTENT, ""),
    JobNotFoundError: (status.HTTP_404_NOT_FOUND, "job_id: "),
    AmbiguousJobIdError: (status.HTTP_400_BAD_REQUEST, ""),
    RobotNotFoundError: (status.HTTP_404_NOT_FOUND, "robot_id: "),
    JobStateError: (status.HTTP_409_CONFLICT, ""),
    IdempotencyConflictError: (status.HTTP_409_CONFLICT, ""),
    RobotInUseError: (status.HTTP_409_CONFLICT, ""),
}


def _refusal(status_code: int, field: str) -> Callable[[Request, Exception], Awaitable[Response]]:
    async def refuse(request: Request, exc: Exception) -> Response:
        return JSONResponse({"detail": f"{field}{exc}"}, status_code=status_code)

    return refuse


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

    for error, (status_code, field) in REFUSALS.items():
        app.add_exception_handler(error, _refusal(status_code, field))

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
