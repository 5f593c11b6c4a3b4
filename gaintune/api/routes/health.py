"""Liveness and readiness (the database answers) and the Prometheus metrics."""

from __future__ import annotations

from fastapi import APIRouter, Request, Response
from prometheus_client import CONTENT_TYPE_LATEST, generate_latest

from gaintune.api.deps import Reader, StoreDep
from gaintune.api.schemas import Health

router = APIRouter(tags=["health"])


@router.get("/healthz")
def health(store: StoreDep) -> Health:
    return Health(status="ok", database=store.db.engine.dialect.name, jobs=store.counts())


@router.get(
    "/metrics",
    dependencies=[Reader],
    response_class=Response,
    responses={200: {"content": {CONTENT_TYPE_LATEST: {}}}},
)
def metrics(request: Request) -> Response:
    """Prometheus text format: requests, jobs by state, queue wait, iteration time,
    worker restarts (`api.observability`)."""
    return Response(generate_latest(request.app.state.metrics), media_type=CONTENT_TYPE_LATEST)
