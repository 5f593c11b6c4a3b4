"""A run's executor as configured (a study's `executor:` block, `--dask`,
GAINTUNE_DASK_SCHEDULER), and the executor it builds: `tuner.executor.LocalExecutor` or
`tuner.dask_executor.DaskExecutor`."""

from __future__ import annotations

import re
from dataclasses import KW_ONLY, dataclass
from typing import Literal

from gaintune.sim.errors import InputError
from gaintune.tuner.dask_executor import DaskExecutor
from gaintune.tuner.executor import DEFAULT_CHUNK_STEPS, Executor, LocalExecutor

SCHEDULER_ADDRESS = re.compile(r"^(tcp|tls|inproc|ws|wss)://\S+$")


def scheduler_address(scheduler: str) -> str:
    """`--dask ADDRESS`, checked here (its reachability by the first iteration)."""
    if not SCHEDULER_ADDRESS.match(scheduler):
        raise InputError(f"--dask: {scheduler!r} is not a scheduler address (tcp://host:8786)")
    return scheduler


def dask_config(scheduler: str, chunk_steps: int = DEFAULT_CHUNK_STEPS) -> ExecutorConfig:
    """A Dask executor on a checked address, with the default retries."""
    return ExecutorConfig("dask", scheduler_address(scheduler), chunk_steps)


@dataclass(frozen=True)
class ExecutorConfig:
    """A study's `executor:` block, `--dask` or GAINTUNE_DASK_SCHEDULER."""

    kind: Literal["local", "dask"] = "local"
    scheduler: str | None = None
    chunk_steps: int = DEFAULT_CHUNK_STEPS
    _: KW_ONLY  # Dask's retry settings by name
    retries: int = 3
    backoff_s: float = 1.0
    connect_timeout_s: float = 10.0

    def build(self) -> Executor:
        if self.kind == "local":
            return LocalExecutor()
        if not self.scheduler:
            raise InputError("executor.scheduler: a Dask scheduler address (tcp://host:8786)")
        return DaskExecutor(
            self.scheduler,
            chunk_steps=self.chunk_steps,
            retries=self.retries,
            backoff_s=self.backoff_s,
            connect_timeout_s=self.connect_timeout_s,
        )
