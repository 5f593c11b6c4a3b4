"""`gaintune serve` (API + supervised workers) and `gaintune worker`."""

from __future__ import annotations

import datetime as dt
import logging
import math
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, NoReturn

import typer

from gaintune.console import console, user_errors
from gaintune.sim.errors import InputError
from gaintune.startup import collector_paused

if TYPE_CHECKING:  # the service's modules load only when a service command runs
    from fastapi import FastAPI

    from gaintune.api.settings import Settings

log = logging.getLogger("gaintune.serve")


def settings_env(settings: object) -> dict[str, str]:
    """The settings as GAINTUNE_* variables, so worker processes share them."""
    from gaintune.api.settings import Settings

    assert isinstance(settings, Settings)
    env = dict(os.environ)
    for name, value in settings.model_dump().items():
        if value is not None:
            env[f"GAINTUNE_{name.upper()}"] = str(value)
    env["GAINTUNE_DB_URL"] = settings.database_url
    return env


def worker_command(env: dict[str, str]) -> list[str]:
    """`gaintune worker` on this process's interpreter and this process's package.

    `python -m` would put the working folder first on the path, so a worker started from
    another checkout's folder would run that checkout's code under this server: `-P`
    leaves it out, and PYTHONPATH names the folder this server's `gaintune` came from
    (`env` is changed in place)."""
    import gaintune

    source = str(Path(gaintune.__file__).resolve().parents[1])
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [source, env.get("PYTHONPATH")]))
    return [sys.executable, "-P", "-m", "gaintune", "worker"]


class ForkedWorker:
    """A worker forked from this process, with the part of `subprocess.Popen` that the
    supervisor uses (its watch thread and its stop may wait at once: one lock)."""

    def __init__(self, pid: int) -> None:
        self.pid = pid
        self.returncode: int | None = None
        self._lock = threading.Lock()

    def poll(self) -> int | None:
        with self._lock:
            if self.returncode is None:
                pid, status = os.waitpid(self.pid, os.WNOHANG)
                if pid:
                    self.returncode = os.waitstatus_to_exitcode(status)
        return self.returncode

    def wait(self, timeout: float | None = None) -> int:
        deadline = None if timeout is None else time.monotonic() + timeout
        while (code := self.poll()) is None:
            if deadline is not None and time.monotonic() >= deadline:
                raise subprocess.TimeoutExpired(f"worker {self.pid}", timeout or 0.0)
            time.sleep(0.02)
        return code

    def terminate(self) -> None:
        self._signal(signal.SIGTERM)

    def kill(self) -> None:
        self._signal(signal.SIGKILL)

    def _signal(self, sig: signal.Signals) -> None:
        if self.poll() is None:
            os.kill(self.pid, sig)


def fork_worker(env: dict[str, str]) -> ForkedWorker:
    """`gaintune worker` in a child of this process, which has imported all it needs: the
    child starts at once, where a new interpreter would import the simulator and the
    service again (about 2 s of CPU each) and hold its own copy of them in memory."""
    for stream in (sys.stdout, sys.stderr):  # or the child writes the parent's buffer too
        stream.flush()
    pid = os.fork()
    if pid:
        return ForkedWorker(pid)
    code = 1
    try:  # the child: never back into the server's code
        os.environ.clear()
        os.environ.update(env)
        name_this_process(b"gaintune-worker")  # its command line is serve's
        worker()
    except BaseException:
        log.exception("worker %d failed", os.getpid())
    finally:
        exit_now(code)


def name_this_process(name: bytes) -> None:
    """The name `ps -o comm`, `top` and `pgrep` show (Linux; at most 15 bytes)."""
    if sys.platform.startswith("linux"):
        import ctypes

        pr_set_name = 15
        ctypes.CDLL(None, use_errno=True).prctl(pr_set_name, ctypes.c_char_p(name[:15]))


Worker = subprocess.Popen[bytes] | ForkedWorker


class Supervisor:
    """Keeps N `gaintune worker` processes alive; one that dies is started again.

    The first ones are forked from `serve` before it serves (one thread then, no database
    connection open), the ones that replace a worker later are new interpreters: a fork
    from the serving process would copy locks its other threads may hold at that moment
    (numba's compiler lock, for one, while a request simulates)."""

    def __init__(self, count: int, env: dict[str, str]) -> None:
        self.count, self.env = count, env
        self.processes: list[Worker] = []
        self.restarts = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._watch, daemon=True, name="supervisor")

    def _spawn(self, fork: bool = False) -> Worker:
        env = {**self.env, "GAINTUNE_SUPERVISOR_PID": str(os.getpid())}
        if fork:
            return fork_worker(env)
        return subprocess.Popen(worker_command(env), env=env)

    def start(self, fork: bool = False) -> None:
        """Start the workers; forked from this process if `fork` and it runs one thread."""
        fork = fork and threading.active_count() == 1
        self.processes = [self._spawn(fork) for _ in range(self.count)]
        self._thread.start()

    def _watch(self) -> None:
        while not self._stop.wait(0.5):
            for i, proc in enumerate(self.processes):
                if proc.poll() is not None and not self._stop.is_set():
                    log.warning(
                        "worker %d (pid %d) exited with %s; starting a new one",
                        i,
                        proc.pid,
                        proc.returncode,
                    )
                    self.processes[i] = self._spawn()
                    self.restarts += 1

    def begin_stop(self) -> None:
        """SIGTERM to every worker, once: each abandons its iteration at the next chunk
        and gives its job back, while the API finishes its open requests."""
        if self._stop.is_set():
            return
        self._stop.set()
        live = [proc for proc in self.processes if proc.poll() is None]
        log.info("stopping %d worker(s); each gives its job back to the queue", len(live))
        for proc in live:
            proc.terminate()

    def stop(self, deadline: float) -> None:
        """Stop the workers by `deadline` (time.monotonic()); one still busy then is
        killed: its job goes back to the queue when its lease expires, and resumes from
        its last checkpoint (the iteration it was in is done again)."""
        self.begin_stop()
        for i, proc in enumerate(self.processes):
            try:
                code = proc.wait(max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                log.warning(
                    "worker %d (pid %d) still busy at the shutdown deadline; killed (a job "
                    "it still held resumes from its checkpoint once its lease expires)",
                    i,
                    proc.pid,
                )
                proc.kill()
                code = proc.wait()
            log.info("worker %d (pid %d) exited with %s", i, proc.pid, code)


def service_settings(db: str | None, data_dir: Path | None) -> Settings:
    """The environment's settings with --db and --data-dir applied."""
    from gaintune.api.settings import Settings

    overrides: dict[str, object] = {}
    if db:
        overrides["db_url"] = db
    if data_dir:
        overrides["data_dir"] = data_dir
    return Settings(**overrides)  # type: ignore[arg-type]


def serve(
    host: Annotated[str, typer.Option(help="address to listen on")] = "127.0.0.1",
    port: Annotated[int, typer.Option(help="port")] = 8000,
    db: Annotated[str | None, typer.Option(help="SQLAlchemy URL (default: SQLite file)")] = None,
    workers: Annotated[int, typer.Option(help="worker processes to run")] = 1,
    data_dir: Annotated[Path | None, typer.Option(help="data directory (SQLite file)")] = None,
) -> None:
    """Start the HTTP API and its worker processes (Ctrl-C stops both)."""
    with collector_paused():
        import uvicorn

        from gaintune.api.db import upgrade_schema
        from gaintune.api.main import create_app
        from gaintune.api.observability import configure_logging
        from gaintune.api.serving import DrainingServer

    settings = service_settings(db, data_dir)
    if workers < 0:
        raise typer.BadParameter("must be >= 0", param_hint="--workers")
    configure_logging()
    log.info("database schema at revision %s", upgrade_schema(settings.database_url))
    supervisor = Supervisor(workers, settings_env(settings))
    supervisor.start(fork=True)
    log.info(
        "gaintune on http://%s:%d (docs at /docs), %d worker(s), database %s",
        host,
        port,
        workers,
        settings.database_url,
    )
    # uvicorn shuts down gracefully on SIGTERM and then raises the signal again into the
    # handler it found: by default that ends the process on the spot, before the workers
    # are stopped and have given their jobs back. This handler makes it unwind instead.
    signal.signal(signal.SIGTERM, _exit_on_sigterm)
    server: DrainingServer | None = None
    app: FastAPI | None = None
    code = 0
    try:
        app = create_app(settings, worker_restarts=lambda: supervisor.restarts)
        server = DrainingServer(
            uvicorn.Config(
                app,
                host=host,
                port=port,
                log_level="warning",
                # a share of the budget for open requests; the workers drain meanwhile
                timeout_graceful_shutdown=math.ceil(settings.shutdown_seconds / 2),
            ),
            supervisor.begin_stop,
        )
        server.run()
    except SystemExit as stopped:  # SIGTERM (_exit_on_sigterm), or uvicorn's own exit
        code = stopped.code if isinstance(stopped.code, int) else 1
    except KeyboardInterrupt:  # Ctrl-C: typer's code for it
        code = 130
    finally:
        signalled = server.stopping_since if server is not None else None
        supervisor.stop((signalled or time.monotonic()) + settings.shutdown_seconds)
        if app is not None:
            app.state.db.dispose()
        since = f", {time.monotonic() - signalled:.1f} s after the signal" if signalled else ""
        log.info("stopped%s", since)
    exit_now(code)


def _exit_on_sigterm(signum: int, frame: object) -> None:
    raise SystemExit(128 + signum)


def exit_now(code: int) -> NoReturn:
    """End a service process that has stopped cleanly without the interpreter's teardown.

    Once serve's workers have exited, or a worker has given its job back, nothing is left
    to do but free memory: the teardown of the modules a service imports (numba, scipy,
    pinocchio, FastAPI, ...) took 0.5 s for each of the two processes at rest and several
    seconds on a loaded machine (the worker is niced), which SIGTERM's 5 s budget paid
    twice, the worker's inside serve's. The log is flushed and closed first."""
    logging.shutdown()
    for stream in (sys.stdout, sys.stderr):
        stream.flush()
    os._exit(code)


def worker(
    db: Annotated[str | None, typer.Option(help="SQLAlchemy URL of the job queue")] = None,
) -> None:
    """Run one worker: claim jobs from the database until stopped."""
    with collector_paused():
        from gaintune.api.observability import configure_logging
        from gaintune.api.settings import Settings
        from gaintune.api.worker import run_worker

    configure_logging()
    settings = Settings(db_url=db) if db else Settings()
    run_worker(settings)
    exit_now(0)  # stopped: its job, if it had one, is back in the queue


DURATION_UNITS_S = {"s": 1.0, "m": 60.0, "h": 3600.0, "d": 86400.0}


def parse_duration(text: str) -> dt.timedelta:
    """'30d', '12h', '90m' or '45s' as a timedelta; InputError naming --older-than."""
    number, unit = text[:-1], text[-1:]
    try:
        value = float(number)
    except ValueError:
        value = math.nan
    if unit not in DURATION_UNITS_S or not math.isfinite(value) or value < 0:
        raise InputError(f"--older-than: {text!r} is not an age such as 30d, 12h, 90m or 45s")
    return dt.timedelta(seconds=value * DURATION_UNITS_S[unit])


db_app = typer.Typer(help="The service's database.", no_args_is_help=True)


@db_app.command("upgrade")
def db_upgrade(
    db: Annotated[str | None, typer.Option(help="SQLAlchemy URL (default: SQLite file)")] = None,
    data_dir: Annotated[Path | None, typer.Option(help="data directory (SQLite file)")] = None,
) -> None:
    """Create the database or bring it to this version's schema (Alembic migrations,
    idempotent). `gaintune serve` and `gaintune worker` run it at their start; the app
    itself never migrates."""
    from gaintune.api.db import upgrade_schema

    settings = service_settings(db, data_dir)
    console.print(f"database schema at revision {upgrade_schema(settings.database_url)}")


def prune(
    older_than: Annotated[
        str, typer.Option("--older-than", help="age since the job finished: 30d, 12h, 90m")
    ],
    db: Annotated[str | None, typer.Option(help="SQLAlchemy URL (default: SQLite file)")] = None,
    data_dir: Annotated[Path | None, typer.Option(help="data directory (SQLite file)")] = None,
) -> None:
    """Delete finished jobs (succeeded, failed, cancelled) older than --older-than."""
    from gaintune.api.db import Database, upgrade_schema
    from gaintune.api.store import JobStore

    with user_errors():
        age = parse_duration(older_than)
    settings = service_settings(db, data_dir)
    upgrade_schema(settings.database_url)
    database = Database(settings.database_url)
    try:
        removed = JobStore(database).prune(age)
    finally:
        database.dispose()
    console.print(f"deleted {removed} finished job(s) older than {older_than}")
