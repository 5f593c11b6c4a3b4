"""Where the compiled kernels are cached, and the hash that names the simulator's code.

Numba invalidates a cached function only when its own file changes, not when a function
it inlines from another file does, so the kernels are cached in a folder named by a hash
of this package's sources: any edit to `sim/` starts a fresh cache instead of running
stale machine code. Nothing here runs at import: the program's entry points (the command
line, the server and its workers, the benchmarks) call `configure_kernel_cache` once,
which also removes the folders of sources nobody has run for `STALE_CACHE_DAYS`. Without
it the kernels use the default folder and nothing is pruned.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import time
from functools import cache
from pathlib import Path

STALE_CACHE_DAYS = 30

_chosen: list[Path] = []  # the folder configure_kernel_cache chose, if it was called


@cache
def source_hash() -> str:
    """Identifies the simulator's code (kernel cache folder, checkpoint fingerprints)."""
    digest = hashlib.sha256()
    for path in sorted(Path(__file__).parent.rglob("*.py")):
        digest.update(path.read_bytes())
    return digest.hexdigest()[:16]


def default_cache_root() -> Path:
    base = os.environ.get("GAINTUNE_CACHE_DIR") or os.path.join(
        os.environ.get("XDG_CACHE_HOME", os.path.expanduser("~/.cache")), "gaintune"
    )
    return Path(base) / "numba"


def kernel_cache_dir() -> Path:
    """The folder the kernels compiled from now on are cached in."""
    return _chosen[-1] if _chosen else default_cache_root() / source_hash()


def configure_kernel_cache(root: Path | None = None) -> Path:
    """Cache kernels under root/<source hash> (default: `GAINTUNE_CACHE_DIR` or
    ~/.cache/gaintune) and prune the stale folders beside it; returns the folder."""
    folder = (root or default_cache_root()) / source_hash()
    _chosen.append(folder)
    prune_stale_caches(folder)
    return folder


def prune_stale_caches(current: Path, max_age_days: float = STALE_CACHE_DAYS) -> list[Path]:
    """Remove the sibling cache folders not used for max_age_days; mark `current` used.

    Another installed version that is still in use touches its own folder at every start,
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
