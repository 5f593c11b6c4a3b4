"""Liveness and readiness: the database answers."""

from __future__ import annotations

from fastapi import APIRouter

from api.deps import StoreDep
from api.models import JobState
from api.schemas import Health

router = APIRouter(tags=["health"])


@router.get("/healthz")
def health(store: StoreDep) -> Health:
    counts = {state.value: store.list(state, 0, 1)[1] for state in JobState}
    return Health(status="ok", database=store.db.engine.dialect.name, jobs=counts)
