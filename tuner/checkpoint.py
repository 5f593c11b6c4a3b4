"""Checkpoints: the whole state of a tuning run after each iteration, behind one interface.

`FileCheckpoint` writes a pickle atomically (temporary file, then rename), so a run
killed while saving keeps the previous checkpoint. The service stores the same state
in its database through its own implementation of `CheckpointStore`.
"""

from __future__ import annotations

import os
import pickle
import tempfile
from pathlib import Path
from typing import Any, Protocol

from sim.errors import InputError


class CheckpointStore(Protocol):
    def save(self, state: dict[str, Any]) -> None: ...

    def load(self) -> dict[str, Any] | None: ...


class CheckpointError(InputError):
    """A checkpoint that cannot be read, or that belongs to another run."""


class FileCheckpoint:
    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)

    def save(self, state: dict[str, Any]) -> None:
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

    def load(self) -> dict[str, Any] | None:
        try:
            with self.path.open("rb") as f:
                state = pickle.load(f)
        except FileNotFoundError:
            return None
        except (pickle.UnpicklingError, EOFError, AttributeError, ImportError) as e:
            raise CheckpointError(f"{self.path}: not a gaintune checkpoint ({e})") from None
        if not isinstance(state, dict) or "fingerprint" not in state:
            raise CheckpointError(f"{self.path}: not a gaintune checkpoint")
        return state


class MemoryCheckpoint:
    """Keeps the last state in memory (tests, and runs that need no resume)."""

    def __init__(self) -> None:
        self.state: dict[str, Any] | None = None
        self.saves = 0

    def save(self, state: dict[str, Any]) -> None:
        self.state = pickle.loads(pickle.dumps(state))
        self.saves += 1

    def load(self) -> dict[str, Any] | None:
        return None if self.state is None else pickle.loads(pickle.dumps(self.state))
