"""Simulation core: plant, actuators, signals, controllers, metrics, objective, runner.

No I/O beyond reading scenario files, no tuning, no HTTP.

Compiled kernels are cached on disk (numba `cache=True`). Numba invalidates a cached
function only when its own file changes, not when a function it calls in another file
does, so the cache lives in a folder named by a hash of this package's sources: any
edit to `sim/` starts a fresh cache instead of running stale machine code.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path


def _source_hash() -> str:
    digest = hashlib.sha256()
    for path in sorted(Path(__file__).parent.rglob("*.py")):
        digest.update(path.read_bytes())
    return digest.hexdigest()[:16]


def _configure_numba_cache() -> None:
    import numba

    base = os.environ.get("GAINTUNE_CACHE_DIR") or os.path.join(
        os.environ.get("XDG_CACHE_HOME", os.path.expanduser("~/.cache")), "gaintune"
    )
    numba.config.CACHE_DIR = os.path.join(base, "numba", _source_hash())  # type: ignore[attr-defined]


_configure_numba_cache()
