"""The previous simulation core, measured in the same run as the current one.

A temporary git worktree of `PREVIOUS_REF` (the last commit of the batch-outer kernel,
before the batch-inner core) runs that tree's own benchmark scripts in a child process
with that tree first on the path, so both cores are timed on the same machine state.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PREVIOUS_REF = "90e7f54"


@contextmanager
def previous_tree(ref: str = PREVIOUS_REF) -> Iterator[Path | None]:
    """The worktree of `ref`, or None (with a note on stderr) where git cannot make it."""
    with tempfile.TemporaryDirectory(prefix="gaintune-previous-") as scratch:
        tree = Path(scratch) / "tree"
        made = subprocess.run(
            ["git", "-C", str(ROOT), "worktree", "add", "--detach", str(tree), ref],
            capture_output=True,
            text=True,
        )
        if made.returncode != 0:
            print(f"previous core not measured: {made.stderr.strip()}", file=sys.stderr)
            yield None
            return
        try:
            yield tree
        finally:
            subprocess.run(
                ["git", "-C", str(ROOT), "worktree", "remove", "--force", str(tree)],
                capture_output=True,
            )


def run_script(tree: Path, script: str, *args: str) -> str:
    """stdout of the tree's `python -m benchmarks.NAME args` (`script` is its path,
    benchmarks/NAME.py), with the tree's packages imported first."""
    env = {**os.environ, "PYTHONPATH": str(tree)}
    module = Path(script).with_suffix("").as_posix().replace("/", ".")
    child = subprocess.run(
        [sys.executable, "-m", module, *args],
        cwd=tree,
        env=env,
        check=True,
        capture_output=True,
        text=True,
    )
    return child.stdout
