"""`gaintune studies`: the studies that ship inside the package, listed or copied out."""

from __future__ import annotations

import shutil
from pathlib import Path
from typing import Annotated

import typer

from gaintune.console import console, user_errors
from gaintune.sim.errors import InputError
from gaintune.tuner.study import SHIPPED_STUDIES, study_names


def studies(
    copy_to: Annotated[
        Path | None,
        typer.Option(
            "--copy-to",
            help="copy every study with its scenarios and robot files into this new folder",
        ),
    ] = None,
) -> None:
    """List the shipped studies by the names the service takes (`"study":
    "examples/quick"`), or copy them out to edit and tune your own."""
    if copy_to is None:
        for name in study_names(SHIPPED_STUDIES):
            print(name)
        return
    with user_errors():
        if copy_to.exists():
            raise InputError(f"--copy-to: {copy_to} exists; give a new folder")
        # the whole tree: studies name their scenario files by relative paths (../scenarios)
        try:
            shutil.copytree(SHIPPED_STUDIES, copy_to, ignore=shutil.ignore_patterns("__pycache__"))
        except OSError as e:
            raise InputError(f"--copy-to: {copy_to}: {e.strerror or e}") from None
    console.print(
        f"{len(study_names(copy_to))} studies copied to {copy_to}; e.g. "
        f"`gaintune tune {copy_to / 'examples' / 'quick.yaml'}`",
        highlight=False,
    )
