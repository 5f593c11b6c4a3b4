"""Old spellings of options, kept working but out of the help: every command names a
concept one way (`--iterations`, as the service's job body does), and a script written
for an older spelling (`--iters`) still runs."""

from __future__ import annotations

from typing import Annotated

import typer

from gaintune.sim.errors import InputError

# the old spelling of --iterations (tune, batch and report took --iters)
ItersAlias = Annotated[
    int | None, typer.Option("--iters", hidden=True, help="old spelling of --iterations")
]


def either_spelling(value: int | None, old: int | None, name: str, old_name: str) -> int | None:
    """The option's value, given under its name or its old one (not both, differently)."""
    if old is None:
        return value
    if value is not None and value != old:
        raise InputError(f"{name}: given as {value} and, as {old_name}, as {old}; give one")
    return old
