"""`gaintune report`: the paper's cases as report.md, report.json and figures."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated, Any

import typer

from gaintune.console import console, err_console, user_errors
from gaintune.options import ItersAlias, either_spelling
from gaintune.report.case import Figure, Responses
from gaintune.sim.errors import InputError


def draw(figure: Figure, out: Path) -> Path:
    """One of a case's figures as out/fig_<name>.png."""
    from gaintune.plots import plot_arm, plot_responses, plot_sweep

    path = out / f"fig_{figure.name}.png"
    if isinstance(figure, Responses):
        runs = figure.runs
        plot = plot_arm if runs and runs[0].joints else plot_responses  # arm mode: all joints
        return plot(runs, path)
    return plot_sweep(
        figure.values,
        figure.series,
        path,
        figure.xlabel,
        figure.title,
        log_x=figure.log_x,
        bound=figure.bound,
        ylabel=figure.ylabel,
    )


def parse_seeds(text: str) -> list[int]:
    """'1-4' or '1,3,5' -> the seeds."""
    seeds: list[int] = []
    for part in text.split(","):
        low, dash, high = part.strip().partition("-")
        try:
            seeds += list(range(int(low), int(high) + 1)) if dash else [int(low)]
        except ValueError:
            raise InputError(f"--seeds: {text!r}; give e.g. 1-4 or 1,3,5") from None
    if not seeds or min(seeds) < 0:
        raise InputError(f"--seeds: {text!r}; give e.g. 1-4 or 1,3,5")
    return seeds


def report(
    folder: Annotated[Path, typer.Argument(help="folder of case studies, e.g. studies/paper")],
    *,
    out: Annotated[Path, typer.Option(help="output folder")],
    gains_from: Annotated[
        Path | None,
        typer.Option(help="load <controller>.yaml best-gain files from here instead of tuning"),
    ] = None,
    iterations: Annotated[int | None, typer.Option(help="override the nominal iterations")] = None,
    particles: Annotated[int | None, typer.Option(help="override the particles")] = None,
    seed: Annotated[
        int | None, typer.Option(help="override the nominal study's seed", min=0)
    ] = None,
    seeds: Annotated[
        str | None,
        typer.Option(
            help="tune once per seed (e.g. 1-4) into OUT/seed-N, and compare their headline "
            "figures in OUT/seeds.md"
        ),
    ] = None,
    defaults: Annotated[
        bool, typer.Option(help="evaluate the controllers' default gains instead of tuning")
    ] = False,
    iters: ItersAlias = None,
) -> None:
    """Tune on the nominal case (or load gains), evaluate all cases, write the report."""
    from gaintune.report import run_report
    from gaintune.report.seeds import headline, seeds_markdown
    from gaintune.sim.controllers import PAPER_CONTROLLERS
    from gaintune.sim.warmup import build_missing

    with user_errors():
        iterations = either_spelling(iterations, iters, "--iterations", "--iters")
        if defaults and gains_from is not None:
            raise InputError("--defaults and --gains-from: give one of them")
        if seeds is not None and (seed is not None or gains_from is not None or defaults):
            raise InputError("--seeds: tunes every seed; drop --seed, --gains-from, --defaults")
        chosen = parse_seeds(seeds) if seeds is not None else [seed]
        build_missing(PAPER_CONTROLLERS, ["joint"])  # the paper's cases run joint mode
        by_seed: dict[int, dict[str, dict[str, object]]] = {}
        for current in chosen:
            result = run_report(
                folder,
                gains_from=gains_from,
                iterations=iterations,
                particles=particles,
                progress=lambda msg: err_console.print(f"[dim]{msg}[/]"),
                defaults=defaults,
                seed=current,
            )
            target = out if seeds is None else out / f"seed-{current}"
            provenance = {
                "folder": str(folder),
                "gains_from": str(gains_from) if gains_from else None,
                "iterations": iterations,
                "particles": particles,
                "default_gains": defaults,
                "seed": current,
            }
            write_report(result, target, str(folder), provenance, quiet=seeds is not None)
            if current is not None:
                by_seed[current] = headline(result)
    if seeds is not None:
        text = seeds_markdown(str(folder), by_seed)
        (out / "seeds.md").write_text(text)
        (out / "seeds.json").write_text(
            json.dumps({str(k): v for k, v in by_seed.items()}, indent=2)
        )
        console.print(text)
        console.print(f"written: {out}/seed-N/ for seeds {seeds}, {out}/seeds.md, seeds.json")


def write_report(
    result: Any, out: Path, folder: str, provenance: dict[str, Any], quiet: bool = False
) -> None:
    """report.md, report.json, the figures and the tuned gains of one report."""
    from gaintune.report.document import json_document, markdown
    from gaintune.tuner.best_gains import write_best_gains

    out.mkdir(parents=True, exist_ok=True)
    for controller, tuned in result.tuning.items():
        write_best_gains(tuned, out / "gains" / f"{controller}.yaml", "paper-nominal")
    (out / "report.json").write_text(json.dumps(json_document(result, provenance), indent=2))
    (out / "report.md").write_text(markdown(result, folder))
    written = [draw(f, out) for summary in result.summaries.values() for f in summary.figures()]
    if not quiet:
        console.print((out / "report.md").read_text())
    console.print(
        f"written: {out}/report.md, report.json, {len(written)} figures"
        + (", gains/*.yaml" if result.tuning else "")
    )
