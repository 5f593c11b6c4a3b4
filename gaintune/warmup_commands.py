"""`gaintune warmup`: compile the kernels ahead of the first run, every core busy."""

from __future__ import annotations

import time
from typing import Annotated

import typer
from rich.table import Table

from gaintune.console import console, err_console, user_errors
from gaintune.sim.cache import kernel_cache_root
from gaintune.sim.controllers import CONTROLLERS, get_controller
from gaintune.sim.warmup import KINDS, warm_up


def warmup(
    controllers: Annotated[
        list[str] | None,
        typer.Option(
            "--controller",
            "-c",
            help=f"a controller to build (repeatable; default: all: {', '.join(CONTROLLERS)})",
        ),
    ] = None,
    arm: Annotated[
        bool, typer.Option("--arm/--no-arm", help="also arm mode's kernels (--mode arm studies)")
    ] = False,
    jobs: Annotated[
        int | None, typer.Option("--jobs", "-j", min=1, help="processes (default: one per core)")
    ] = None,
) -> None:
    """Compile the simulation kernels now, in parallel, into the kernel cache, so that
    later runs of this version on this machine compile nothing (the Dockerfile and CI
    run it once)."""
    with user_errors():
        names = [get_controller(name).name for name in controllers or list(CONTROLLERS)]
    kinds = KINDS if arm else ("joint",)
    root = kernel_cache_root()
    err_console.print(
        f"building the {' and '.join(kinds)} kernels of {len(names)} controller(s) into {root} "
        "(each compiles once per version and machine)...",
        highlight=False,
    )
    started = time.perf_counter()
    built = warm_up(names, kinds, jobs, root)
    table = Table(title=f"kernels ({time.perf_counter() - started:.1f} s in all)")
    for column in ("controller", "mode", "compiled", "seconds"):
        table.add_column(column, justify="right" if column == "seconds" else "left")
    for b in built:
        compiled = ", ".join(f"{kernel} {s:.1f} s" for kernel, s in b.compiled) or "cached"
        table.add_row(b.controller, b.kind, compiled, f"{b.seconds:.1f}")
    console.print(table)
