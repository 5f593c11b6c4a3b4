"""Start `gaintune serve` as a child process and wait until it answers (tests, benchmarks)."""

from __future__ import annotations

import contextlib
import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import httpx

ROOT = Path(__file__).resolve().parents[1]  # the checkout: servers run from it


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@dataclass
class ServerProcess:
    url: str
    process: subprocess.Popen[bytes]
    data_dir: Path
    log_path: Path

    def client(self, token: str | None = None) -> httpx.Client:
        headers = {"Authorization": f"Bearer {token}"} if token else {}
        return httpx.Client(base_url=self.url, timeout=30.0, headers=headers)

    def log_tail(self, lines: int = 40) -> str:
        """The end of this server's log without the request lines (the polls): what
        happened, for a failure's message."""
        kept = [line for line in self.log_path.read_text().splitlines() if '"request"' not in line]
        return f"--- {self.log_path}:\n" + "\n".join(kept[-lines:])

    def kill(self) -> None:
        """SIGKILL the serving process; its workers notice and stop by themselves."""
        self.process.kill()
        self.process.wait(10)

    def stop(self) -> None:
        if self.process.poll() is None:
            self.process.terminate()
            try:
                self.process.wait(30)
            except subprocess.TimeoutExpired:
                self.process.kill()


def start_server(
    data_dir: Path,
    workers: int = 1,
    db: str | None = None,
    timeout_s: float = 60.0,
    port: int | None = None,
    preexec: Callable[[], None] | None = None,
    **env: str,
) -> ServerProcess:
    """`gaintune serve` on a loopback port (a free one unless given), with short leases
    for quick takeovers; `preexec` runs in the child before serve (a resource limit)."""
    port = port or free_port()
    options = ["--port", str(port), "--workers", str(workers), "--data-dir", str(data_dir)]
    if db:
        options += ["--db", db]
    environment = {
        **os.environ,
        "GAINTUNE_LEASE_SECONDS": "3",
        "GAINTUNE_HEARTBEAT_SECONDS": "0.5",
        "GAINTUNE_POLL_SECONDS": "0.1",
        **env,
    }
    command = [sys.executable, "-m", "gaintune", "serve", *options]
    return launch(
        command, data_dir, port, cwd=ROOT, env=environment, timeout_s=timeout_s, preexec=preexec
    )


def launch(
    command: list[str],
    data_dir: Path,
    port: int,
    *,
    cwd: Path,
    env: dict[str, str],
    timeout_s: float = 60.0,
    preexec: Callable[[], None] | None = None,
) -> ServerProcess:
    """A `gaintune serve` command line (serving on `port`, its data in `data_dir`) started
    and waited for until /healthz answers; its output goes to DATA_DIR/serve-PORT.log."""
    data_dir.mkdir(parents=True, exist_ok=True)
    log_path = data_dir / f"serve-{port}.log"
    with log_path.open("wb") as log:
        process = subprocess.Popen(
            command, cwd=cwd, env=env, stdout=log, stderr=log, preexec_fn=preexec
        )
    server = ServerProcess(f"http://127.0.0.1:{port}", process, data_dir, log_path)
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if process.poll() is not None:
            raise RuntimeError(f"gaintune serve exited; see {log_path}")
        try:
            if httpx.get(f"{server.url}/healthz", timeout=1.0).status_code == 200:
                return server
        except httpx.HTTPError:
            pass
        time.sleep(0.2)
    server.stop()
    raise RuntimeError(f"gaintune serve did not answer within {timeout_s:.0f} s")


def wait_until(
    condition: Callable[[], bool],
    what: str,
    timeout_s: float,
    poll_s: float = 0.05,
    explain: Callable[[], str] = lambda: "",
) -> None:
    """Poll a condition; fail naming what did not happen, and what `explain` says of why
    (a guard against a hang, not a speed test)."""
    deadline = time.monotonic() + timeout_s
    while not condition():
        if time.monotonic() >= deadline:
            raise AssertionError(f"not within {timeout_s:.0f} s: {what}\n{explain()}")
        time.sleep(poll_s)


def worker_pid(job: dict[str, Any]) -> int:
    """The pid of the worker process a job's `worker` field names (host:pid:suffix)."""
    return int(str(job["worker"]).split(":")[1])


def exited(pid: int) -> bool:
    """Gone, or a zombie nobody reaped yet (it runs nothing either way); reads /proc."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except FileNotFoundError:
        return True
    return stat.rsplit(")", 1)[1].split()[0] in ("Z", "X")


def process_report(pid: int, log_path: Path, timeout_s: float = 5.0) -> str:
    """Where a process that should have exited is: its state, parent and threads (each
    one's state and kernel wait channel, from /proc) and, for a worker, every thread's
    Python stack, which SIGUSR1 makes it write to its log (`api.worker.run_worker`)."""
    try:
        status = Path(f"/proc/{pid}/status").read_text().splitlines()
        tasks = sorted(Path(f"/proc/{pid}/task").iterdir())
    except FileNotFoundError:
        return f"--- process {pid}: gone"
    kept = [line for line in status if line.split(":")[0] in ("Name", "State", "PPid", "Threads")]
    for task in tasks:
        with contextlib.suppress(FileNotFoundError):
            stat = (task / "stat").read_text()
            name, fields = stat[stat.index("(") + 1 : stat.rindex(")")], stat.rsplit(")", 1)[1]
            wchan = (task / "wchan").read_text()
            kept.append(f"thread {task.name} {name}: state {fields.split()[0]}, waits in {wchan}")
    size = log_path.stat().st_size
    with contextlib.suppress(ProcessLookupError):
        os.kill(pid, signal.SIGUSR1)
        deadline = time.monotonic() + timeout_s  # until the stacks are written, or not
        while log_path.stat().st_size == size and time.monotonic() < deadline:
            time.sleep(0.05)
        time.sleep(0.2)  # the rest of the threads' stacks
    stacks = log_path.read_bytes()[size:].decode(errors="replace")
    return f"--- process {pid}:\n" + "\n".join(kept) + "\n--- its stacks:\n" + stacks


def migrated_app(settings: Any) -> Any:
    """The service's app in-process on a database brought to the current schema first, as
    `gaintune db upgrade` (or `gaintune serve`'s start) does."""
    from gaintune.api.db import upgrade_schema
    from gaintune.api.main import create_app

    upgrade_schema(settings.database_url)
    return create_app(settings)
