"""ORM tables. Kept apart from the HTTP schemas (`api.schemas`)."""

from __future__ import annotations

import datetime as dt
import enum
from typing import Any

from sqlalchemy import JSON, DateTime, Enum, Float, Integer, LargeBinary, String, Text
from sqlalchemy.orm import DeclarativeBase, Mapped, mapped_column


class Base(DeclarativeBase):
    pass


class JobState(enum.StrEnum):
    QUEUED = "queued"
    RUNNING = "running"
    SUCCEEDED = "succeeded"
    FAILED = "failed"
    CANCELLED = "cancelled"

    def is_finished(self) -> bool:
        return self in (JobState.SUCCEEDED, JobState.FAILED, JobState.CANCELLED)


def _values(states: type[JobState]) -> list[str]:
    return [state.value for state in states]


def utcnow() -> dt.datetime:
    """Naive UTC: stored the same way by SQLite and PostgreSQL, compared in SQL."""
    return dt.datetime.now(dt.UTC).replace(tzinfo=None)


class Job(Base):
    __tablename__ = "jobs"

    id: Mapped[str] = mapped_column(String(36), primary_key=True)
    # a plain VARCHAR of the state's value, as before the column was typed
    state: Mapped[JobState] = mapped_column(
        Enum(
            JobState, native_enum=False, length=16, values_callable=_values, validate_strings=True
        ),
        index=True,
        default=JobState.QUEUED,
    )
    controller: Mapped[str] = mapped_column(String(32))
    optimizer: Mapped[str] = mapped_column(String(32))
    request: Mapped[dict[str, Any]] = mapped_column(JSON)
    created_at: Mapped[dt.datetime] = mapped_column(DateTime(), default=utcnow, index=True)
    started_at: Mapped[dt.datetime | None] = mapped_column(DateTime())
    finished_at: Mapped[dt.datetime | None] = mapped_column(DateTime())
    attempts: Mapped[int] = mapped_column(Integer, default=0)
    lease_owner: Mapped[str | None] = mapped_column(String(128))
    lease_expires_at: Mapped[dt.datetime | None] = mapped_column(DateTime(), index=True)
    cancel_requested: Mapped[bool] = mapped_column(default=False)
    iteration: Mapped[int] = mapped_column(Integer, default=0)
    total_iterations: Mapped[int] = mapped_column(Integer)
    # candidates per iteration, as the spec resolved them (None for jobs stored before)
    particles: Mapped[int | None] = mapped_column(Integer)
    best_objective: Mapped[float | None] = mapped_column(Float)
    history: Mapped[list[dict[str, Any]]] = mapped_column(JSON, default=list)
    checkpoint: Mapped[bytes | None] = mapped_column(LargeBinary)
    result: Mapped[dict[str, Any] | None] = mapped_column(JSON)
    gains_yaml: Mapped[str | None] = mapped_column(Text)
    error: Mapped[str | None] = mapped_column(Text)
    # the client's Idempotency-Key (unique) and the sha256 of the request it came with
    idempotency_key: Mapped[str | None] = mapped_column(String(200), unique=True, index=True)
    request_sha256: Mapped[str | None] = mapped_column(String(64))
    client: Mapped[str | None] = mapped_column(String(64), index=True)  # for the quota
    # what a running job's worker is doing between iterations, e.g. compiling a kernel
    phase: Mapped[str | None] = mapped_column(String(200))


class Robot(Base):
    """An uploaded URDF, addressed by the sha256 of its bytes."""

    __tablename__ = "robots"

    id: Mapped[str] = mapped_column(String(64), primary_key=True)  # sha256, hex
    name: Mapped[str] = mapped_column(String(200))
    size_bytes: Mapped[int] = mapped_column(Integer)
    joints: Mapped[list[str]] = mapped_column(JSON)
    mass_kg: Mapped[float] = mapped_column(Float)
    created_at: Mapped[dt.datetime] = mapped_column(DateTime(), default=utcnow)
    urdf: Mapped[bytes] = mapped_column(LargeBinary)
    client: Mapped[str | None] = mapped_column(String(64), index=True)  # for the quota
