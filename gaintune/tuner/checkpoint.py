"""Checkpoints: the whole state of a tuning run after each iteration, behind one interface.

`FileCheckpoint` writes a pickle atomically (temporary file, then rename), so a run
killed while saving keeps the previous checkpoint. The service stores the same state
in its database through its own implementation of `CheckpointStore`.
"""

from __future__ import annotations

import os
import pickle
import tempfile
from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from gaintune.sim.errors import InputError
from gaintune.tuner.results import IterationRecord, JointResult


@dataclass(frozen=True, kw_only=True)
class StageState:
    """Where a run of several stages (`tuner.joints`: one per moving joint) is: the joint
    whose state the checkpoint holds, and what the joints before it found."""

    joint: str
    offset: int  # iterations of the joints before this one
    held: dict[str, dict[str, float]]  # every joint's gains so far, by joint
    per_joint: dict[str, JointResult]  # each joint tuned before this one, in order
    history: tuple[IterationRecord, ...]  # their iterations, numbered across the run

    @classmethod
    def of_mapping(cls, stage: dict[str, Any]) -> StageState:
        """A stage as the versions before this record wrote it (a dict of these fields,
        each joint's run a dict of `JointResult`'s)."""
        return cls(
            joint=stage["joint"],
            offset=int(stage["offset"]),
            held=dict(stage["held"]),
            per_joint={j: JointResult(**run) for j, run in stage["per_joint"].items()},
            history=tuple(stage["history"]),
        )


@dataclass(kw_only=True)
class RunState:
    """Everything a tuning run needs to continue exactly where it stopped."""

    fingerprint: str  # the run it belongs to (spec, scenarios, simulator's sources)
    iteration: int  # iterations done
    # the optimiser's own state (`Optimizer.state()`), handed back to its `restore()`:
    # each engine keeps what it needs (a swarm, a sampler's trials), so the loop and the
    # checkpoint have no business with its keys
    optimizer: dict[str, Any]
    history: list[IterationRecord]  # per iteration of this run (or this stage)
    best_unit: np.ndarray  # the best point so far, in the unit box
    best_objective: float
    elapsed_s: float
    stage: StageState | None = None  # a run of several stages: which one, and before it

    @property
    def offset(self) -> int:
        """Iterations of the stages before this one: a staged run's progress is
        `offset + iteration` of its whole `total_iterations`."""
        return 0 if self.stage is None else self.stage.offset


def run_state(loaded: object, source: str) -> RunState:
    """A loaded checkpoint as a RunState; CheckpointError for anything else. An older
    version's is converted (a dict, or a stage held as a dict), and then resumed or
    refused by its fingerprint like any other."""
    names = {f.name for f in fields(RunState)}
    if isinstance(loaded, dict) and set(loaded) in (names, names - {"stage"}):
        loaded = RunState(**loaded)
    if not isinstance(loaded, RunState):
        raise CheckpointError(f"{source}: not a gaintune checkpoint")
    stage: object = loaded.stage  # a dict in the checkpoints of earlier versions
    if isinstance(stage, dict):
        try:
            return replace(loaded, stage=StageState.of_mapping(stage))
        except (KeyError, TypeError, AttributeError) as e:
            raise CheckpointError(f"{source}: not a gaintune checkpoint ({e!r})") from None
    return loaded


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
