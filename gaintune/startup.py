"""Imports of a program's long-lived modules with Python's cyclic collector paused.

Importing the command line, and the service's modules behind `serve` and `worker`,
creates hundreds of thousands of objects that live as long as the process (numba's
typing tables, scipy, pinocchio, FastAPI's and pydantic's models). While they are made
the collector runs again and again over all those made so far, none of them garbage:
`gaintune --help` took 1.5 s of CPU with it and 1.1 s without (docs/performance.md).
Paused for the imports, and the survivors frozen afterwards (`gc.freeze`: moved where no
later collection walks them), what the running program makes itself is collected as
before, and its full collections no longer walk the modules.
"""

from __future__ import annotations

import gc
from collections.abc import Iterator
from contextlib import contextmanager


@contextmanager
def collector_paused() -> Iterator[None]:
    """Pause the collector while the body imports; freeze what it leaves (nestable)."""
    was_enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        gc.freeze()
        if was_enabled:
            gc.enable()
