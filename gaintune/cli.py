"""The `gaintune` command line.

Every user error (a bad file, an unknown name, a gain out of bounds) prints one clear
message naming the field and exits with code 2; no traceback.
"""

from __future__ import annotations

import csv
import json
import math
import sys
from pathlib import Path
from typing import Annotated, Any

import numpy as np
import typer

from gaintune import (
    batch_commands,
    excite_commands,
    identify_commands,
    remote_commands,
    report_commands,
    robustness_commands,
    service_commands,
    studies_commands,
    tune_commands,
    warmup_commands,
)
from gaintune.choices import CONTROLLER_NAMES
from gaintune.console import (
    console,
    err_console,
    metrics_table,
    show_kernel_compiles,
    user_errors,
)
from gaintune.gain_files import load_gains_file, refuse_other_controller
from gaintune.sim.controllers import parse_assignments
from gaintune.sim.errors import InputError
from gaintune.sim.objective import ObjectiveWeights
from gaintune.sim.runtime import configure_process
from gaintune.sim.scenario import Scenario

app = typer.Typer(
    add_completion=False,
    no_args_is_help=True,
    help="Controller-gain tuning for robot manipulators.",
)


@app.callback()
def start() -> None:
    """Controller-gain tuning for robot manipulators."""
    configure_process()  # the program starts here: one BLAS thread, the kernel cache
    show_kernel_compiles()


def sample_with_joints(result: Any) -> dict[str, Any]:
    """The JSON metrics; in arm mode with every joint's under `joints`."""
    row: dict[str, Any] = result.sample()
    if result.joints:
        row["joints"] = {name: joint.sample() for name, joint in result.joints.items()}
    return row


@app.command()
def simulate(
    *,
    scenario: Annotated[
        Path | None,
        typer.Option(help="scenario YAML file (default: the scenarios a best-gain file holds)"),
    ] = None,
    controller: Annotated[
        list[str] | None,
        typer.Option(
            help=f"controller ({CONTROLLER_NAMES}) or 'all'; repeatable; default: the gains file's"
        ),
    ] = None,
    gains: Annotated[Path | None, typer.Option(help="gains YAML (e.g. a best-gain file)")] = None,
    set_: Annotated[
        list[str] | None, typer.Option("--set", help="override one gain: name=value (repeatable)")
    ] = None,
    as_json: Annotated[bool, typer.Option("--json", help="print metrics as JSON")] = False,
    plot: Annotated[Path | None, typer.Option(help="save a PNG of the responses")] = None,
) -> None:
    """Simulate controllers on a scenario and print their metrics.

    With a best-gain file and no --scenario, re-simulates every scenario the file was
    scored on: the metrics reproduce those written in the file.
    """
    with user_errors():
        scenarios, names, runs = _simulation_runs(
            scenario, controller, gains, set_, plot is not None
        )
    _print_metrics(scenarios, names, runs, scenario_given=scenario is not None, as_json=as_json)
    if plot is not None:
        from gaintune.plots import plot_arm, plot_responses

        for i, (name, results) in enumerate(runs.items()):
            target = plot if i == 0 else plot.with_name(f"{plot.stem}_{name}{plot.suffix}")
            out = (plot_arm if results[0].joints else plot_responses)(results, target)
            (err_console if as_json else console).print(f"plot written to {out}")


def _simulation_runs(
    scenario: Path | None,
    controller: list[str] | None,
    gains: Path | None,
    set_: list[str] | None,
    record: bool,
) -> tuple[list[Scenario], list[str], dict[str, list[Any]]]:
    """`simulate`'s scenarios, controller names and results (by scenario name, one per
    controller in order); InputError for a combination of options that names none."""
    from gaintune.sim.controllers import CONTROLLERS
    from gaintune.sim.runner import simulate as run
    from gaintune.sim.scenario import load_scenario

    scenarios = [load_scenario(scenario)] if scenario is not None else []
    joint = str(scenarios[0].joint) if scenarios else None
    overrides = parse_assignments(set_ or [])
    file_controller: str | None = None
    file_gains: dict[str, float] = {}
    embedded: list[Scenario] = []
    weights = ObjectiveWeights()
    if gains is not None:
        file_controller, file_gains, embedded, weights = load_gains_file(gains, joint)
    scenarios = scenarios or embedded
    if not scenarios:
        raise InputError("--scenario: give a scenario file (or a best-gain file with --gains)")
    names = controller or ([file_controller] if file_controller else [])
    names = list(CONTROLLERS) if names == ["all"] else names
    if not names:
        raise InputError("--controller: give a controller name or 'all'")
    if (gains is not None or overrides) and len(names) != 1:
        raise InputError("--gains/--set: give exactly one --controller")
    refuse_other_controller(file_controller, names[0])
    runs = {
        sc.name: [
            run(
                sc,
                name,
                {**file_gains, **overrides},
                record=record,
                weights=weights,
            )
            for name in names
        ]
        for sc in scenarios
    }
    return scenarios, names, runs


def _print_metrics(
    scenarios: list[Scenario],
    names: list[str],
    runs: dict[str, list[Any]],
    *,
    scenario_given: bool,
    as_json: bool,
) -> None:
    """`simulate`'s metrics: JSON (one controller's alone; one scenario's alone when
    --scenario named it), or a table per scenario and one per arm result's joints."""
    by_scenario = {
        sc: {r.controller: sample_with_joints(r) for r in results} for sc, results in runs.items()
    }
    if as_json:
        if scenario_given:
            rows = by_scenario[scenarios[0].name]
            print(json.dumps(rows[names[0]] if len(names) == 1 else rows, indent=2))
        else:
            single = len(names) == 1
            print(
                json.dumps(
                    {sc: (rows[names[0]] if single else rows) for sc, rows in by_scenario.items()},
                    indent=2,
                )
            )
        return
    for sc in scenarios:
        console.print(metrics_table(f"{sc.name} ({sc.duration_s:g} s)", by_scenario[sc.name]))
        for result in runs[sc.name]:
            if result.joints:
                rows = {n: j.sample() for n, j in result.joints.items()}
                console.print(
                    metrics_table(
                        f"{sc.name}: {result.controller}, every joint",
                        rows,
                        first_column="joint",
                    )
                )


def read_recording(path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Columns t, ref, y of a CSV file with a header row."""
    try:
        with path.open(newline="") as f:
            reader = csv.DictReader(f)
            missing = {"t", "ref", "y"} - set(reader.fieldnames or [])
            if missing:
                raise InputError(
                    f"{path}: missing column(s) {', '.join(sorted(missing))}; "
                    "expected a header t,ref,y"
                )
            rows = [(float(r["t"]), float(r["ref"]), float(r["y"])) for r in reader]
    except FileNotFoundError:
        raise InputError(f"{path}: no such file") from None
    except (TypeError, ValueError) as e:
        if isinstance(e, InputError):
            raise
        raise InputError(f"{path}: every t, ref, y value must be a number ({e})") from None
    if len(rows) < 2:
        raise InputError(f"{path}: needs at least two rows of data")
    data = np.array(rows)
    if not np.all(np.isfinite(data)):
        raise InputError(f"{path}: t, ref and y must be finite numbers")
    if np.any(np.diff(data[:, 0]) <= 0):
        raise InputError(f"{path}: column t must be strictly increasing")
    return data[:, 0], data[:, 1], data[:, 2]


@app.command()
def metrics(
    *,
    csv_path: Annotated[
        Path | None, typer.Option("--csv", help="CSV with columns t,ref,y (rad)")
    ] = None,
    bag: Annotated[
        Path | None,
        typer.Option(
            help="or a rosbag2 folder, .db3 or .mcap file: the joint's reference and "
            "feedback in the trajectory controller's state"
        ),
    ] = None,
    joint: identify_commands.BagJointOption = None,
    controller_state_topic: identify_commands.ControllerStateTopicOption = None,
    as_json: Annotated[bool, typer.Option("--json", help="print metrics as JSON")] = False,
    settling_band: Annotated[float, typer.Option(help="settling band, fraction")] = 0.01,
    rise_high: Annotated[float, typer.Option(help="rise-time upper limit, fraction")] = 0.9,
) -> None:
    """Step metrics of a recorded response (e.g. a log from a real robot)."""
    from gaintune.ident.rosbag_log import BagTopics, read_bag_recording
    from gaintune.sim.metrics import MetricsOptions, metrics_of_recording

    with user_errors():
        if not 0.0 < rise_high <= 1.0 or not 0.0 < settling_band < 1.0:
            raise InputError("--rise-high must be in (0, 1] and --settling-band in (0, 1)")
        if (csv_path is None) == (bag is None):
            raise InputError("give the recording as --csv FILE or --bag BAG (one of them)")
        if bag is not None:
            t, ref, y = read_bag_recording(bag, BagTopics(joint, controller_state_topic))
        else:
            assert csv_path is not None
            t, ref, y = read_recording(csv_path)
        values = metrics_of_recording(t, ref, y, MetricsOptions((0.0, rise_high), settling_band))
    clean = {k: (v if math.isfinite(v) else None) for k, v in values.items()}
    if as_json:
        print(json.dumps(clean, indent=2))
    else:
        console.print(metrics_table(str(csv_path or bag), {"recording": clean}))


app.command()(tune_commands.tune)
app.command()(batch_commands.batch)
app.command()(tune_commands.export)
app.command()(report_commands.report)
app.command()(service_commands.serve)
app.command()(service_commands.worker)
app.command()(service_commands.prune)
app.command()(remote_commands.submit)
app.command()(robustness_commands.robustness)
app.command()(excite_commands.excite)
app.command()(identify_commands.identify)
app.command()(remote_commands.jobs)
app.command()(remote_commands.wait)
app.command()(remote_commands.download)
app.command()(warmup_commands.warmup)
app.command()(studies_commands.studies)
app.add_typer(service_commands.db_app, name="db")


def main(argv: list[str] | None = None) -> int:
    """Entry point usable from tests: returns the exit code instead of exiting."""
    try:
        app(args=argv, prog_name="gaintune")
    except SystemExit as e:
        return e.code if isinstance(e.code, int) else (0 if e.code is None else 1)
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
