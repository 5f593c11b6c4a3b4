"""Liveness and readiness: the database answers."""

from __future__ import annotations

from fastapi import APIRouter

from api.deps import StoreDep
from api.schemas import Health

router = APIRouter(tags=["health"])


@router.get("/healthz")
def health(store: StoreDep) -> Health:
    return Health(status="ok", database=store.db.engine.dialect.name, jobs=store.counts())
