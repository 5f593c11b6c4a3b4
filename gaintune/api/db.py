"""Engine and sessions: SQLite (WAL, busy timeout) by default, PostgreSQL the same way.

Database errors are translated once, in `session_scope`, into `StorageError`.
"""

from __future__ import annotations

import zlib
from collections.abc import Iterator
from contextlib import contextmanager
from importlib.resources import files
from pathlib import Path
from typing import Any, TypeVar

from sqlalchemy import Engine, create_engine, event, text
from sqlalchemy.exc import SQLAlchemyError
from sqlalchemy.orm import Session, sessionmaker

Row = TypeVar("Row")  # a mapped class's instance (`api.models`)
SQLITE_BUSY_TIMEOUT_MS = 10_000
# the Alembic scripts, data of this package (importlib.resources; a folder on disk, as
# Alembic reads it, once installed)
MIGRATIONS = Path(str(files("gaintune.api") / "migrations"))


class StorageError(RuntimeError):
    """The database failed (unreachable, locked for too long, schema missing)."""


def ensure_sqlite_folder(url: str) -> None:
    if url.startswith("sqlite"):
        path = url.split("///", 1)[-1]
        if path and path != ":memory:":
            Path(path).parent.mkdir(parents=True, exist_ok=True)


def make_engine(url: str) -> Engine:
    if url.startswith("sqlite"):
        ensure_sqlite_folder(url)
        engine = create_engine(
            url, connect_args={"timeout": SQLITE_BUSY_TIMEOUT_MS / 1000, "check_same_thread": False}
        )

        @event.listens_for(engine, "connect")
        def _sqlite_pragmas(connection: Any, record: Any) -> None:
            cursor = connection.cursor()
            cursor.execute("PRAGMA journal_mode=WAL")
            cursor.execute(f"PRAGMA busy_timeout={SQLITE_BUSY_TIMEOUT_MS}")
            cursor.execute("PRAGMA synchronous=NORMAL")
            cursor.execute("PRAGMA foreign_keys=ON")
            cursor.close()

        return engine
    return create_engine(url, pool_pre_ping=True, pool_size=5, max_overflow=10)


class Database:
    def __init__(self, url: str) -> None:
        self.url = url
        self.engine = make_engine(url)
        self._sessions = sessionmaker(self.engine, expire_on_commit=False)

    @property
    def is_sqlite(self) -> bool:
        return self.engine.dialect.name == "sqlite"

    @contextmanager
    def session(self) -> Iterator[Session]:
        """One transaction: committed on success, rolled back on any error."""
        session = self._sessions()
        try:
            yield session
            session.commit()
        except SQLAlchemyError as e:
            session.rollback()
            raise StorageError(f"database error: {e.__class__.__name__}: {e}") from e
        except BaseException:
            session.rollback()
            raise
        finally:
            session.close()

    def get(self, model: type[Row], key: str, missing: Exception) -> Row:
        """The row of `model` whose primary key is `key` (readable after its session);
        raises `missing`, the resource's not-found error, when there is none."""
        with self.session() as s:
            row = s.get(model, key)
            if row is None:
                raise missing
            return row

    def lock(self, session: Session, name: str) -> None:
        """Serialise the transactions that take the lock `name` until this one ends: on
        SQLite the database's write lock (BEGIN IMMEDIATE, waiting up to the busy
        timeout), on PostgreSQL a transaction-scoped advisory lock on the name's hash.
        Take the first before any statement of the session: a read-then-write (a quota)
        is then atomic. A second lock in the same session is free on SQLite."""
        connection = session.connection()
        if self.is_sqlite:
            if not connection.connection.driver_connection.in_transaction:  # type: ignore[union-attr]
                connection.exec_driver_sql("BEGIN IMMEDIATE")
        else:
            key = zlib.crc32(name.encode())
            connection.execute(text("SELECT pg_advisory_xact_lock(:key)"), {"key": key})

    def dispose(self) -> None:
        self.engine.dispose()


def upgrade_schema(url: str) -> str:
    """Bring the schema to the newest Alembic revision (idempotent); returns it."""
    from alembic import command
    from alembic.config import Config
    from alembic.script import ScriptDirectory

    ensure_sqlite_folder(url)
    config = Config()
    config.set_main_option("script_location", str(MIGRATIONS))
    config.set_main_option("sqlalchemy.url", url.replace("%", "%%"))
    config.attributes["configure_logger"] = False
    command.upgrade(config, "head")
    return str(ScriptDirectory.from_config(config).get_current_head())
