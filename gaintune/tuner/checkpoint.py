"""Checkpoints: the whole state of a tuning run after each iteration, behind one interface.

`FileCheckpoint` writes a pickle atomically (temporary file, then rename), so a run
killed while saving keeps the previous checkpoint. The service stores the same state
in its database through its own implementation of `CheckpointStore`.
"""

from __future__ import annotations

import os
import pickle
import tempfile
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from gaintune.sim.errors import InputError


@dataclass(kw_only=True)
class RunState:
    """Everything a tuning run needs to continue exactly where it stopped."""

    fingerprint: str  # the run it belongs to (spec, scenarios, simulator's sources)
    iteration: int  # iterations done
    optimizer: dict[str, Any]  # the optimiser's own state (`Optimizer.state()`)
    history: list[Any]  # `tuner.tuning.IterationRecord` per iteration
    best_unit: np.ndarray  # the best point so far, in the unit box
    best_objective: float
    elapsed_s: float
    # a run of several stages (`tuner.joints`): which one this state is of, and what the
    # stages before it found
    stage: dict[str, Any] | None = None

    @property
    def offset(self) -> int:
        """Iterations of the stages before this one: a staged run's progress is
        `offset + iteration` of its whole `total_iterations`."""
        return int((self.stage or {}).get("offset", 0))


def run_state(loaded: object, source: str) -> RunState:
    """A loaded checkpoint as a RunState (an older version's dict is converted, and then
    refused by its fingerprint); CheckpointError for anything else."""
    if isinstance(loaded, RunState):
        return loaded
    names = {f.name for f in fields(RunState)}
    if isinstance(loaded, dict) and set(loaded) in (names, names - {"stage"}):
        return RunState(**loaded)
    raise CheckpointError(f"{source}: not a gaintune checkpoint")


class CheckpointStore(Protocol):
    def save(self, state: RunState) -> None: ...

    def load(self) -> RunState | None: ...


class CheckpointError(InputError):
    """A checkpoint that cannot be read, or that belongs to another run."""


class FileCheckpoint:
    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)

    def save(self, state: RunState) -> None:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=self.path.parent, prefix=self.path.name, suffix=".tmp")
        try:
            with os.fdopen(fd, "wb") as f:
                pickle.dump(state, f, protocol=pickle.HIGHEST_PROTOCOL)
                f.flush()
                os.fsync(f.fileno())
            os.replace(tmp, self.path)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise

    def load(self) -> RunState | None:
        try:
            with self.path.open("rb") as f:
                state = pickle.load(f)
        except FileNotFoundError:
            return None
        except (pickle.UnpicklingError, EOFError, AttributeError, ImportError) as e:
            raise CheckpointError(f"{self.path}: not a gaintune checkpoint ({e})") from None
        return run_state(state, str(self.path))


class MemoryCheckpoint:
    """Keeps the last state in memory (tests, and runs that need no resume)."""

    def __init__(self) -> None:
        self.state: RunState | None = None
        self.saves = 0

    def save(self, state: RunState) -> None:
        self.state = pickle.loads(pickle.dumps(state))
        self.saves += 1

    def load(self) -> RunState | None:
        return None if self.state is None else pickle.loads(pickle.dumps(self.state))
