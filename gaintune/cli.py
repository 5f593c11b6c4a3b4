"""The `gaintune` command line.

Every user error (a bad file, an unknown name, a gain out of bounds) prints one clear
message naming the field and exits with code 2; no traceback.
"""

from __future__ import annotations

import csv
import json
import math
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Annotated, Any

import numpy as np
import typer
from rich.console import Console
from rich.table import Table

app = typer.Typer(
    add_completion=False,
    no_args_is_help=True,
    help="Controller-gain tuning for robot manipulators.",
)
err_console = Console(stderr=True)
console = Console()
console.width = max(console.width, 120)  # the metrics table needs about 115 columns

USER_ERROR_EXIT = 2

TABLE_COLUMNS = (
    ("rise_time_s", "t_r (s)", "{:.4f}"),
    ("overshoot_pct", "M_p (%)", "{:.3f}"),
    ("settling_time_s", "t_s (s)", "{:.4f}"),
    ("steady_state_error_deg", "e_ss (deg)", "{:.5f}"),
    ("max_steady_error_deg", "max e (deg)", "{:.5f}"),
    ("rms_error_deg", "rms e (deg)", "{:.4f}"),
    ("chattering_nm", "TV(tau) (Nm)", "{:.1f}"),
    ("objective", "J", "{:.3f}"),
)


@contextmanager
def user_errors() -> Iterator[None]:
    """Turn the library's validation errors into one message and exit code 2."""
    try:
        yield
    except (ValueError, KeyError) as e:
        err_console.print(f"[bold red]error:[/] {e}", markup=True, highlight=False)
        raise typer.Exit(USER_ERROR_EXIT) from None


def _fmt(value: Any, pattern: str) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "-"
    if isinstance(value, bool):
        return "yes" if value else "no"
    return pattern.format(value)


def metrics_table(title: str, rows: dict[str, dict[str, Any]]) -> Table:
    table = Table(title=title)
    table.add_column("controller")
    for _, header, _ in TABLE_COLUMNS:
        table.add_column(header, justify="right")
    table.add_column("ok")
    for name, metrics in rows.items():
        table.add_row(
            name,
            *(_fmt(metrics.get(k), p) for k, _, p in TABLE_COLUMNS),
            _fmt(metrics.get("success"), ""),
        )
    return table


def parse_assignments(assignments: list[str]) -> dict[str, float]:
    gains: dict[str, float] = {}
    for item in assignments:
        name, sep, value = item.partition("=")
        if not sep or not name:
            raise ValueError(f"--set: expected name=value, got {item!r}")
        try:
            gains[name.strip()] = float(value)
        except ValueError:
            raise ValueError(f"--set {name}: {value!r} is not a number") from None
    return gains


@app.command()
def simulate(
    scenario: Annotated[Path, typer.Option(help="scenario YAML file")],
    controller: Annotated[
        list[str],
        typer.Option(help="controller name (pid, smc, ladrc, dosmc) or 'all'; may be repeated"),
    ],
    gains: Annotated[Path | None, typer.Option(help="gains YAML (e.g. a best-gain file)")] = None,
    set_: Annotated[
        list[str] | None, typer.Option("--set", help="override one gain: name=value (repeatable)")
    ] = None,
    as_json: Annotated[bool, typer.Option("--json", help="print metrics as JSON")] = False,
    plot: Annotated[Path | None, typer.Option(help="save a PNG of the responses")] = None,
) -> None:
    """Simulate controllers on a scenario and print their metrics."""
    from sim.controllers import CONTROLLERS
    from sim.runner import simulate as run
    from sim.scenario import load_scenario
    from tuner.gains_file import read_gains

    with user_errors():
        sc = load_scenario(scenario)
        names = list(CONTROLLERS) if controller == ["all"] else controller
        overrides = parse_assignments(set_ or [])
        file_controller: str | None = None
        file_gains: dict[str, float] = {}
        if gains is not None:
            file_controller, file_gains = read_gains(gains, str(sc.joint))
        if (gains is not None or overrides) and len(names) != 1:
            raise ValueError("--gains/--set: give exactly one --controller")
        if file_controller is not None and file_controller != names[0]:
            raise ValueError(
                f"--gains: the file holds {file_controller} gains, not {names[0]} gains"
            )
        results = [
            run(sc, name, {**file_gains, **overrides}, record_torque=plot is not None)
            for name in names
        ]
    rows = {r.controller: r.sample() for r in results}
    if as_json:
        print(json.dumps(rows[names[0]] if len(names) == 1 else rows, indent=2))
    else:
        console.print(metrics_table(f"{sc.name} ({sc.duration_s:g} s)", rows))
    if plot is not None:
        from gaintune.plots import plot_responses

        out = plot_responses(results, plot)
        (err_console if as_json else console).print(f"plot written to {out}")


def read_recording(path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Columns t, ref, y of a CSV file with a header row."""
    try:
        with path.open(newline="") as f:
            reader = csv.DictReader(f)
            missing = {"t", "ref", "y"} - set(reader.fieldnames or [])
            if missing:
                raise ValueError(
                    f"{path}: missing column(s) {', '.join(sorted(missing))}; "
                    "expected a header t,ref,y"
                )
            rows = [(float(r["t"]), float(r["ref"]), float(r["y"])) for r in reader]
    except FileNotFoundError:
        raise ValueError(f"{path}: no such file") from None
    except (TypeError, ValueError) as e:
        if str(e).startswith(str(path)):
            raise
        raise ValueError(f"{path}: every t, ref, y value must be a number ({e})") from None
    if len(rows) < 2:
        raise ValueError(f"{path}: needs at least two rows of data")
    data = np.array(rows)
    if not np.all(np.isfinite(data)):
        raise ValueError(f"{path}: t, ref and y must be finite numbers")
    if np.any(np.diff(data[:, 0]) <= 0):
        raise ValueError(f"{path}: column t must be strictly increasing")
    return data[:, 0], data[:, 1], data[:, 2]


@app.command()
def metrics(
    csv_path: Annotated[Path, typer.Option("--csv", help="CSV with columns t,ref,y (rad)")],
    as_json: Annotated[bool, typer.Option("--json", help="print metrics as JSON")] = False,
    settling_band: Annotated[float, typer.Option(help="settling band, fraction")] = 0.01,
    rise_high: Annotated[float, typer.Option(help="rise-time upper limit, fraction")] = 0.9,
) -> None:
    """Step metrics of a recorded response (e.g. a log from a real robot)."""
    from sim.metrics import MetricsOptions, metrics_of_recording

    with user_errors():
        if not 0.0 < rise_high <= 1.0 or not 0.0 < settling_band < 1.0:
            raise ValueError("--rise-high must be in (0, 1] and --settling-band in (0, 1)")
        t, ref, y = read_recording(csv_path)
        values = metrics_of_recording(t, ref, y, MetricsOptions((0.0, rise_high), settling_band))
    clean = {k: (v if math.isfinite(v) else None) for k, v in values.items()}
    if as_json:
        print(json.dumps(clean, indent=2))
    else:
        console.print(metrics_table(str(csv_path), {"recording": clean}))


def main(argv: list[str] | None = None) -> int:
    """Entry point usable from tests: returns the exit code instead of exiting."""
    try:
        app(args=argv, prog_name="gaintune")
    except SystemExit as e:
        return e.code if isinstance(e.code, int) else (0 if e.code is None else 1)
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
