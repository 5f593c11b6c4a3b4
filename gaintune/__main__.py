"""`gaintune` and `python -m gaintune`: the command line, imported with the collector
paused (`gaintune.startup`)."""

from __future__ import annotations

import sys

from gaintune.startup import collector_paused


def main() -> int:
    """The command line's exit code (the console script `gaintune` exits with it)."""
    with collector_paused():
        from gaintune.cli import main as run_command_line
    return run_command_line()


if __name__ == "__main__":
    sys.exit(main())
