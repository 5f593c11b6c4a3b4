"""`gaintune robustness`: the margins of a gain set on its scenarios, as a table, JSON
or a figure (`tuner.robustness` says what "still works" means)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated, Any

import typer

from gaintune.choices import CONTROLLER_NAMES
from gaintune.console import console, err_console, margins_table, user_errors
from gaintune.sim.errors import InputError


def robustness(
    gains: Annotated[Path, typer.Argument(help="gains YAML: a best-gain file or {gains: ...}")],
    scenario: Annotated[
        list[Path] | None,
        typer.Option(help="scenario YAML (repeatable; default: the best-gain file's)"),
    ] = None,
    controller: Annotated[
        str | None,
        typer.Option(help=f"controller ({CONTROLLER_NAMES}), if the gains file does not name it"),
    ] = None,
    as_json: Annotated[bool, typer.Option("--json", help="print the margins as JSON")] = False,
    plot: Annotated[Path | None, typer.Option(help="save a PNG of the sensitivity table")] = None,
) -> None:
    """Delay margin, gain margins, inertia and payload tolerance, noise floor and gain
    sensitivity of one gain set, per scenario."""
    from gaintune.gain_files import load_gains_file
    from gaintune.sim.scenario import load_scenario
    from gaintune.tuner.robustness import scenario_robustness

    with user_errors():
        given = [load_scenario(path) for path in scenario or []]
        joint = str(given[0].joint) if given else None
        file_controller, values, embedded, weights = load_gains_file(gains, joint)
        name = controller or file_controller
        if name is None:
            raise InputError("--controller: the gains file does not name its controller")
        if file_controller is not None and controller and controller != file_controller:
            raise InputError(f"--controller: the file holds {file_controller} gains")
        scenarios = given or embedded
        if not scenarios:
            raise InputError("--scenario: give a scenario file (or a best-gain file)")
        tuned, survival = measured_as(gains)
        report: dict[str, Any] = {}
        for sc in scenarios:
            err_console.print(f"measuring margins on {sc.name} ...", highlight=False)
            report[sc.name] = scenario_robustness(
                sc, name, values, survival=survival, weights=weights, tuned=tuned
            ).to_dict()
    if as_json:
        print(json.dumps({"controller": name, "scenarios": report}, indent=2))
    else:
        console.print(margins_table(f"{name}: robustness", report))
    if plot is not None:
        from gaintune.plots import plot_sensitivity

        out = plot_sensitivity(name, report, plot)
        (err_console if as_json else console).print(f"plot written to {out}")


def measured_as(path: Path) -> tuple[list[str] | None, Any]:
    """The tuned gains and the "still works" definition a best-gain file's margins were
    measured with (the controller's defaults for any other gains file), so that the
    command measures again what tuning wrote."""
    from gaintune.sim.scenario import load_yaml
    from gaintune.tuner.survival import Survival

    document = load_yaml(path)
    if not isinstance(document, dict) or "format_version" not in document:
        return None, Survival()
    written = (document.get("robustness") or {}).get("survival") or {}
    try:
        survival = Survival(**written)
    except TypeError as e:
        raise InputError(f"{path}: robustness.survival: {e}") from None
    tuned = document.get("tuned")
    return (list(tuned) if isinstance(tuned, list) else None), survival
