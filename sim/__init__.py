"""Simulation core: plant, actuators, signals, controllers, metrics, objective, runner.

No I/O beyond reading scenario files, no tuning, no HTTP.

Compiled kernels are cached on disk (numba `cache=True`). Numba invalidates a cached
function only when its own file changes, not when a function it calls in another file
does, so the cache lives in a folder named by a hash of this package's sources: any
edit to `sim/` starts a fresh cache instead of running stale machine code. Folders of
other sources unused for `STALE_CACHE_DAYS` are removed at import.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import time
from pathlib import Path

STALE_CACHE_DAYS = 30


def _source_hash() -> str:
    digest = hashlib.sha256()
    for path in sorted(Path(__file__).parent.rglob("*.py")):
        digest.update(path.read_bytes())
    return digest.hexdigest()[:16]


SOURCE_HASH = _source_hash()  # identifies the simulator's code (cache folder, checkpoints)


def _configure_numba_cache() -> None:
    import numba

    base = os.environ.get("GAINTUNE_CACHE_DIR") or os.path.join(
        os.environ.get("XDG_CACHE_HOME", os.path.expanduser("~/.cache")), "gaintune"
    )
    folder = Path(base) / "numba" / SOURCE_HASH
    numba.config.CACHE_DIR = str(folder)  # type: ignore[attr-defined]
    prune_stale_caches(folder)


def prune_stale_caches(current: Path, max_age_days: float = STALE_CACHE_DAYS) -> list[Path]:
    """Remove the sibling cache folders not used for max_age_days; mark `current` used.

    Another installed version that is still in use touches its own folder at every import,
    so only folders of sources nobody has run for that long go.
    """
    current.mkdir(parents=True, exist_ok=True)
    os.utime(current)
    cutoff = time.time() - max_age_days * 86400.0
    removed = []
    for sibling in current.parent.iterdir():
        try:
            stale = sibling != current and sibling.is_dir() and sibling.stat().st_mtime < cutoff
        except OSError:
            continue  # removed meanwhile by another process
        if stale:
            shutil.rmtree(sibling, ignore_errors=True)
            removed.append(sibling)
    return removed


_configure_numba_cache()
