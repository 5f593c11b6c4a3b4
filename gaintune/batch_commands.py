"""`gaintune batch`: tune every controller of every study in a file or folder, and write
their best-gain YAMLs, plots and summary.json.

A first Ctrl-C stops after the current controller's iteration (`tune_commands`): what was
tuned so far is written; a second aborts at once.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated, Any

import typer
from rich.table import Table

from gaintune.choices import OPTIMIZER_NAMES
from gaintune.console import console, err_console, metrics_table, user_errors
from gaintune.options import ItersAlias, either_spelling
from gaintune.sim.errors import InputError
from gaintune.tune_commands import (
    DaskOption,
    cluster_errors,
    on_executor,
    run_with_progress,
    stop_on_interrupt,
)
from gaintune.tuner.constraints import ConstraintCheck


def study_files(target: Path) -> list[Path]:
    """The study file, or the study files in a folder (its scenario and best-gain files,
    which a folder of studies holds beside them, are passed over, with a note)."""
    from gaintune.sim.scenario import load_yaml
    from gaintune.tuner.study import file_kind

    if target.is_dir():
        files: list[Path] = []
        others: list[Path] = []
        for path in sorted(target.rglob("*.yaml")):
            (files if file_kind(load_yaml(path)) == "study" else others).append(path)
        if not files:
            raise InputError(f"{target}: no study files (*.yaml with `scenarios:`) in this folder")
        if others:
            err_console.print(
                f"[dim]{len(others)} file(s) in {target} are not studies (scenarios, "
                "best gains): not tuned[/]",
                highlight=False,
            )
        return files
    if not target.exists():
        raise InputError(f"{target}: no such file or folder")
    return [target]


def batch(
    target: Annotated[Path, typer.Argument(help="a study YAML file or a folder of them")],
    *,
    out: Annotated[Path, typer.Option(help="results folder")],
    optimizer: Annotated[
        str | None, typer.Option(help=f"override the studies' optimiser: {OPTIMIZER_NAMES}")
    ] = None,
    iterations: Annotated[int | None, typer.Option(help="override iterations")] = None,
    particles: Annotated[int | None, typer.Option(help="override particles")] = None,
    seed: Annotated[int | None, typer.Option(help="override the seed")] = None,
    dask: DaskOption = None,
    iters: ItersAlias = None,
) -> None:
    """Tune every controller of every study; write YAMLs, plots and summary.json."""
    from gaintune.sim.warmup import build_missing
    from gaintune.tuner.study import load_study

    summary: dict[str, Any] = {}
    with user_errors():
        iterations = either_spelling(iterations, iters, "--iterations", "--iters")
        studies = [load_study(path) for path in study_files(target)]
        build_missing(
            [c for st in studies for c in st.spec.controllers],
            [sc.mode for st in studies for sc in (*st.scenarios, *st.validation)],
        )
        for st in studies:
            folder = out / st.name
            specs = {
                c: on_executor(
                    st.tune_spec(
                        c,
                        optimizer=optimizer,
                        iterations=iterations,
                        particles=particles,
                        seed=seed,
                    ),
                    dask,
                )
                for c in st.spec.controllers
            }
            results, stopped = _tune_study(st.name, specs, folder)
            _plot_study(st, results, folder)
            summary[st.name] = {
                name: {
                    "objective": r.best_objective,
                    "gains": r.best_gains,
                    "scenarios": r.scenario_metrics,
                    "iterations": r.iterations_done,
                    "optimizer": r.spec.optimizer,
                    "seed": r.spec.seed,
                }
                for name, r in results.items()
            }
            print_summary(st.name, results)
            if stopped:
                break
    out.mkdir(parents=True, exist_ok=True)
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    console.print(f"results in {out}/ (summary.json, one YAML per controller, PNG plots)")


def _tune_study(study: str, specs: dict[str, Any], folder: Path) -> tuple[dict[str, Any], bool]:
    """Tune each controller's spec in turn, writing its best-gain YAML into `folder`; the
    results, and whether a Ctrl-C stopped the study."""
    from gaintune.tuner.best_gains import write_best_gains
    from gaintune.tuner.checkpoint import FileCheckpoint

    results = {}
    with stop_on_interrupt() as stop, cluster_errors("rerun the batch"):
        for name, spec in specs.items():
            store = FileCheckpoint(folder / f"{name}.yaml.checkpoint")
            results[name] = run_with_progress(spec, store, False, f"{study}: {name}", stop)
            write_best_gains(results[name], folder / f"{name}.yaml", study)
            if stop.requested:
                break
    return results, stop.requested


def _plot_study(st: Any, results: dict[str, Any], folder: Path) -> None:
    """The study's convergence plot, and each scenario's responses with the tuned gains."""
    from gaintune.plots import plot_convergence, plot_responses
    from gaintune.sim.runner import simulate as run

    engines = sorted({r.spec.optimizer.upper() for r in results.values()})
    plot_convergence(
        {n: [(h.iteration, h.best_objective) for h in r.history] for n, r in results.items()},
        folder / "convergence.png",
        f"{st.name}: {', '.join(engines)} convergence",
    )
    for sc in st.scenarios:
        runs = [run(sc, n, r.best_gains, record=True) for n, r in results.items()]
        plot_responses(runs, folder / f"responses_{sc.name}.png")


def print_summary(study: str, results: dict[str, Any]) -> None:
    from gaintune.console import margins_table

    first = next(iter(results.values()))
    for name in first.scenario_metrics:
        rows = {c: r.scenario_metrics[name] for c, r in results.items()}
        console.print(metrics_table(f"{study} / {name}: tuned gains", rows))
        if first.robustness and name in first.robustness:
            margins = {c: r.robustness[name] for c, r in results.items() if r.robustness}
            console.print(margins_table(f"{study} / {name}: margins", margins, "controller"))
    constrained = any(r.constraints is not None for r in results.values())
    table = Table(title=f"{study}: objective (aggregate over scenarios)")
    table.add_column("controller")
    table.add_column("J", justify="right")
    if constrained:
        table.add_column("constraints")
    table.add_column("gains")
    for c, r in results.items():
        tuned = ", ".join(f"{k}={r.best_gains[k]:.4g}" for k in r.space.names)
        cells = [c, f"{r.best_objective:.4f}"]
        if constrained:
            cells.append(constraint_cell(r.constraints))
        table.add_row(*cells, tuned)
    console.print(table)
    if constrained:
        bounds = ", ".join(bound_text(c) for c in first.spec.constraints)
        console.print(f"constraints: {bounds} (on every training scenario)")


def bound_text(constraint: Any) -> str:
    parts = []
    if constraint.low is not None:
        parts.append(f">= {constraint.low:g}")
    if constraint.high is not None:
        parts.append(f"<= {constraint.high:g}")
    return f"{constraint.name} {' and '.join(parts)}"


def constraint_cell(report: ConstraintCheck | None) -> str:
    if report is None:
        return "-"
    return "met" if report.satisfied else f"missed by {report.violation:.3g}"
