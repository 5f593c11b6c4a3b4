"""Databases and servers for the service tests: real SQLite files, real PostgreSQL, real
`gaintune serve` processes on free loopback ports (`tests.server`)."""

from __future__ import annotations

import os
import time
import uuid
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest
from fastapi.testclient import TestClient

from gaintune.api.db import Database, upgrade_schema
from gaintune.api.settings import Settings
from gaintune.api.store import JobStore
from tests.server import ServerProcess, migrated_app

POSTGRES_ADMIN = os.environ.get(
    "GAINTUNE_TEST_POSTGRES", "postgresql+psycopg://127.0.0.1:5432/test"
)


def postgres_unavailable() -> str | None:
    """Why PostgreSQL cannot be used here, or None when it answers."""
    try:
        import psycopg
    except ImportError:
        return "psycopg is not installed"
    try:
        with psycopg.connect(POSTGRES_ADMIN.replace("+psycopg", ""), connect_timeout=3):
            return None
    except Exception as e:
        return f"PostgreSQL at {POSTGRES_ADMIN} is not reachable: {e}"


@pytest.fixture
def postgres_url() -> Iterator[str]:
    """A fresh database on the local PostgreSQL server for one test, dropped afterwards
    (with FORCE: no connection of a test can leak into the next one)."""
    reason = postgres_unavailable()
    if reason:
        pytest.skip(reason)
    import psycopg

    name = f"gaintune_test_{uuid.uuid4().hex[:10]}"
    admin = POSTGRES_ADMIN.replace("+psycopg", "")
    with psycopg.connect(admin, autocommit=True) as conn:
        conn.execute(f'CREATE DATABASE "{name}"')
    url = POSTGRES_ADMIN.rsplit("/", 1)[0] + f"/{name}"
    yield url
    with psycopg.connect(admin, autocommit=True) as conn:
        conn.execute(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)')


@pytest.fixture(params=["sqlite", "postgresql"])
def store(request: pytest.FixtureRequest, tmp_path: Path) -> Iterator[JobStore]:
    """The same store tests on every backend."""
    if request.param == "sqlite":
        url = f"sqlite:///{tmp_path / 'jobs.sqlite'}"
    else:
        url = request.getfixturevalue("postgres_url")
    upgrade_schema(url)
    db = Database(url)
    yield JobStore(db)
    db.dispose()


@pytest.fixture
def settings(tmp_path: Path) -> Settings:
    """A service on a temporary SQLite database (the in-process route tests)."""
    return Settings(data_dir=tmp_path, db_url=f"sqlite:///{tmp_path / 'jobs.sqlite'}")


@pytest.fixture
def client(settings: Settings) -> Iterator[TestClient]:
    with TestClient(migrated_app(settings), raise_server_exceptions=False) as c:
        yield c


Server = ServerProcess


def wait_for(
    client: httpx.Client, job_id: str, states: set[str], timeout_s: float = 120.0
) -> dict[str, object]:
    deadline = time.monotonic() + timeout_s
    job: dict[str, object] = {}
    while time.monotonic() < deadline:
        answer = client.get(f"/jobs/{job_id}")
        if answer.status_code == 429:  # the rate limit, on a long wait: back off
            time.sleep(float(answer.headers.get("retry-after", "1")))
            continue
        job = answer.json()
        if job["state"] in states:
            return job
        time.sleep(0.1)
    raise AssertionError(f"job {job_id} did not reach {states}: {job}")
