"""Route dependencies as annotated aliases: routes read as plain sentences."""

from __future__ import annotations

import hmac
from typing import Annotated

from fastapi import Depends, HTTPException, Path, Request, status

from gaintune.api.robots import RobotStore
from gaintune.api.settings import Settings
from gaintune.api.store import JobStore


def get_settings(request: Request) -> Settings:
    settings: Settings = request.app.state.settings
    return settings


def get_store(request: Request) -> JobStore:
    store: JobStore = request.app.state.store
    return store


def get_robots(request: Request) -> RobotStore:
    robots: RobotStore = request.app.state.robots
    return robots


SettingsDep = Annotated[Settings, Depends(get_settings)]
StoreDep = Annotated[JobStore, Depends(get_store)]
RobotsDep = Annotated[RobotStore, Depends(get_robots)]


def get_job_id(
    job_id: Annotated[str, Path(description="the job's id, or a prefix of it only it has")],
    store: StoreDep,
) -> str:
    """The full id of the job a `/jobs/{job_id}` URL names (`JobStore.resolve`)."""
    return store.resolve(job_id)


JobIdDep = Annotated[str, Depends(get_job_id)]


def _check_token(request: Request, settings: Settings) -> None:
    if not settings.api_token:
        return
    header = request.headers.get("authorization", "")
    scheme, _, token = header.partition(" ")
    if scheme.lower() != "bearer" or not hmac.compare_digest(
        token.encode(), settings.api_token.encode()
    ):
        raise HTTPException(
            status.HTTP_401_UNAUTHORIZED,
            # say where the token lives: a user who meets the 401 has not set it yet
            detail="authorization: send the server's GAINTUNE_API_TOKEN as the header "
            "'Authorization: Bearer <token>' (gaintune's commands and Client send "
            "$GAINTUNE_API_TOKEN when it is set)",
            headers={"WWW-Authenticate": "Bearer"},
        )


def require_token(request: Request, settings: SettingsDep) -> None:
    """Mutating endpoints: the token, when GAINTUNE_API_TOKEN is set."""
    _check_token(request, settings)


def require_read_token(request: Request, settings: SettingsDep) -> None:
    """Reads stay open unless GAINTUNE_PROTECT_READS is set."""
    if settings.protect_reads:
        _check_token(request, settings)


Writer = Depends(require_token)
Reader = Depends(require_read_token)
