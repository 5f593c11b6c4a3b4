"""`gaintune report`: the paper's cases as report.md, report.json and figures."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Annotated, Any

import typer

from gaintune.console import console, err_console, user_errors
from sim.errors import InputError

STEP_COLUMNS = (
    ("rise_time_s", "t_r (s)", "{:.3f}"),
    ("overshoot_pct", "M_p (%)", "{:.3f}"),
    ("settling_time_s", "t_s (s)", "{:.3f}"),
    ("steady_state_error_deg", "e_ss (deg)", "{:.5f}"),
)


def _fmt(value: Any, pattern: str = "{:.4g}") -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "-"
    return pattern.format(value)


def markdown(report: Any, folder: str) -> str:
    lines = [f"# gaintune report: {folder}", ""]
    cases = report.cases
    if "nominal" in cases:
        lines += [
            "## Nominal case (Table 1)",
            "",
            "| controller | scenario | "
            + " | ".join(h for _, h, _ in STEP_COLUMNS)
            + " | max e (deg) | rms e (deg) |",
            "|---|---|" + "---|" * (len(STEP_COLUMNS) + 2),
        ]
        for controller, entry in cases["nominal"].items():
            for scenario, m in entry["scenarios"].items():
                cells = [_fmt(m[k], p) for k, _, p in STEP_COLUMNS]
                lines.append(
                    f"| {controller} | {scenario} | "
                    + " | ".join(cells)
                    + f" | {_fmt(m['max_steady_error_deg'])} | "
                    f"{_fmt(m['rms_error_deg'])} |"
                )
        lines.append("")
    if "disturbance" in cases:
        lines += [
            "## Disturbance case d1 + d2 + d3 (Fig. 9)",
            "",
            "| controller | max steady error (deg) | paper (deg) | per scenario |",
            "|---|---|---|---|",
        ]
        for controller, entry in cases["disturbance"].items():
            per = ", ".join(
                f"{s}: {_fmt(m['max_steady_error_deg'])}" for s, m in entry["scenarios"].items()
            )
            lines.append(
                f"| {controller} | {_fmt(entry['max_steady_error_deg'])} | "
                f"{_fmt(entry['paper_max_steady_error_deg'])} | {per} |"
            )
        lines.append("")
    if "mismatch" in cases:
        lines += [
            "## Model mismatch, b0 from 0.1x to 10x (Fig. 10)",
            "",
            "| controller | error spread (deg) | paper (deg) | max error per factor |",
            "|---|---|---|---|",
        ]
        for controller, entry in cases["mismatch"].items():
            per = ", ".join(
                f"{v:g}x: {_fmt(e)}"
                for v, e in zip(entry["values"], entry["max_steady_error_deg"], strict=True)
            )
            lines.append(
                f"| {controller} | {_fmt(entry['error_spread_deg'])} | "
                f"{_fmt(entry['paper_error_spread_deg'])} | {per} |"
            )
        lines.append("")
    if "noise" in cases:
        lines += ["## Measurement noise, GPIO + PD (Fig. 6)", ""]
        for controller, entry in cases["noise"].items():
            if not isinstance(entry, dict):
                continue
            per = ", ".join(
                f"{v:g} dB: {_fmt(e)}{'' if ok else ' (unstable)'}"
                for v, e, ok in zip(
                    entry["values"], entry["max_steady_error_deg"], entry["stable"], strict=True
                )
            )
            lines.append(
                f"- {controller}: lowest stable SNR {_fmt(entry['min_stable_snr_db'])} "
                f"dB (paper: {entry['paper_min_stable_snr_db']:g} dB; stable = no "
                f"divergence and max error below {entry['stability_bound_deg']:g} "
                f"deg). {per}"
            )
        lines.append("")
    if "delay" in cases:
        steps = next(iter(cases["delay"].values()))["values"]
        lines += [
            "## Actuation delay (not in the paper)",
            "",
            "The same gains with whole control periods between the command and the "
            "actuator: max steady error (deg) and the torque's total variation (Nm).",
            "",
            "| controller | " + " | ".join(f"{v:g} steps" for v in steps) + " |",
            "|---|" + "---|" * len(steps),
        ]
        for controller, entry in cases["delay"].items():
            cells = [
                f"{_fmt(e)} ({_fmt(tv, '{:.0f}')})" if ok else "diverged"
                for e, tv, ok in zip(
                    entry["max_steady_error_deg"],
                    entry["chattering_nm"],
                    entry["success"],
                    strict=True,
                )
            ]
            lines.append(f"| {controller} | " + " | ".join(cells) + " |")
        lines.append("")
    lines += [
        "## Torque budget along each reference",
        "",
        "The command the joint needs to follow the reference at all (D q_d'' + G + "
        "friction + d1, over the actuator's DC gain), against its limit. Friction + d1 "
        "is the part of the link torque that does not depend on the arm; the actuator "
        "delivers at most limit x DC gain.",
        "",
        "| scenario | peak command (Nm) | friction + d1 (Nm) | limit x DC gain (Nm) | "
        "limit (Nm) | time above limit | feasible |",
        "|---|---|---|---|---|---|---|",
    ]
    for scenario, b in report.torque_budgets.items():
        deliverable = b["torque_limit_nm"] * b["actuator_dc_gain"]
        lines.append(
            f"| {scenario} | {b['peak_command_nm']:.1f} | {b['peak_friction_and_d1_nm']:.1f} "
            f"| {deliverable:.2f} | {b['torque_limit_nm']:.0f} | "
            f"{100 * b['time_above_limit_fraction']:.1f} % | "
            f"{'yes' if b['feasible'] else 'no'} |"
        )
    lines += ["", "## Gains", ""]
    for controller, gains in report.gains.items():
        lines.append(f"- {controller}: " + ", ".join(f"{k} = {v:.6g}" for k, v in gains.items()))
    return "\n".join(lines) + "\n"


def figures(report: Any, out: Path) -> list[Path]:
    from gaintune.plots import plot_arm, plot_responses, plot_sweep

    written = []
    for scenario, runs in report.runs.items():
        plot = plot_arm if runs and runs[0].joints else plot_responses  # arm mode: all joints
        written.append(plot(runs, out / f"fig_{scenario}.png"))
    if "mismatch" in report.cases:
        entries = report.cases["mismatch"]
        values = next(iter(entries.values()))["values"]
        written.append(
            plot_sweep(
                values,
                {c: e["max_steady_error_deg"] for c, e in entries.items()},
                out / "fig_mismatch.png",
                "b0 factor (estimate / nominal)",
                "max tracking error against the b0 estimate",
                log_x=True,
            )
        )
    if "delay" in report.cases:
        entries = report.cases["delay"]
        written.append(
            plot_sweep(
                next(iter(entries.values()))["values"],
                {c: e["max_steady_error_deg"] for c, e in entries.items()},
                out / "fig_delay.png",
                "delay between command and actuator (control periods)",
                "max tracking error against actuation delay",
            )
        )
    if "noise" in report.cases:
        entries = {c: e for c, e in report.cases["noise"].items() if isinstance(e, dict)}
        first = next(iter(entries.values()))
        written.append(
            plot_sweep(
                first["values"],
                {f"{c} (GPIO + PD)": e["max_steady_error_deg"] for c, e in entries.items()},
                out / "fig_noise.png",
                "position SNR (dB)",
                "GPIO loop with PD feedback under noise",
                bound=first["stability_bound_deg"],
            )
        )
    return written


def report(
    folder: Annotated[Path, typer.Argument(help="folder of case studies, e.g. studies/paper")],
    out: Annotated[Path, typer.Option(help="output folder")],
    gains_from: Annotated[
        Path | None,
        typer.Option(help="load <controller>.yaml best-gain files from here instead of tuning"),
    ] = None,
    iters: Annotated[int | None, typer.Option(help="override the nominal iterations")] = None,
    particles: Annotated[int | None, typer.Option(help="override the particles")] = None,
    seed: Annotated[
        int | None, typer.Option(help="override the nominal study's seed", min=0)
    ] = None,
    defaults: Annotated[
        bool, typer.Option(help="evaluate the controllers' default gains instead of tuning")
    ] = False,
) -> None:
    """Tune on the nominal case (or load gains), evaluate all cases, write the report."""
    from tuner.export import write_best_gains
    from tuner.report import run_report

    with user_errors():
        if defaults and gains_from is not None:
            raise InputError("--defaults and --gains-from: give one of them")
        result = run_report(
            folder,
            gains_from,
            iters,
            particles,
            progress=lambda msg: err_console.print(f"[dim]{msg}[/]"),
            defaults=defaults,
            seed=seed,
        )
    out.mkdir(parents=True, exist_ok=True)
    for controller, tuned in result.tuning.items():
        write_best_gains(tuned, out / "gains" / f"{controller}.yaml", "paper-nominal")
    document = {
        "gains": result.gains,
        **result.cases,
        "torque_budget": result.torque_budgets,
        "provenance": {
            "folder": str(folder),
            "gains_from": str(gains_from) if gains_from else None,
            "iterations": iters,
            "particles": particles,
            "default_gains": defaults,
        },
    }
    (out / "report.json").write_text(json.dumps(document, indent=2))
    (out / "report.md").write_text(markdown(result, str(folder)))
    written = figures(result, out)
    console.print((out / "report.md").read_text())
    console.print(
        f"written: {out}/report.md, report.json, {len(written)} figures"
        + (", gains/*.yaml" if result.tuning else "")
    )
