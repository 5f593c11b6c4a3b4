"""The headline figures of reports tuned with several seeds, side by side: does a
finding hold for every seed or only for the one a study names?"""

from __future__ import annotations

from typing import Any

from gaintune.report import Report
from gaintune.report.case import fmt


def headline(report: Report) -> dict[str, dict[str, Any]]:
    """figure -> controller -> value (or scenario -> value) of one report."""
    cases = report.cases
    out: dict[str, dict[str, Any]] = {}
    if "disturbance" in cases:
        for controller, entry in cases["disturbance"].items():
            for scenario, m in entry["scenarios"].items():
                key = f"max steady error (deg), {scenario}"
                out.setdefault(key, {})[controller] = m["max_steady_error_deg"]
    if "mismatch" in cases:
        out["mismatch spread (deg)"] = {
            c: e["error_spread_deg"] for c, e in cases["mismatch"].items()
        }
    if "noise" in cases:
        out["lowest stable SNR (dB)"] = {
            c: e["min_stable_snr_db"] for c, e in cases["noise"].items() if isinstance(e, dict)
        }
    if "robustness" in cases:
        for controller, blocks in cases["robustness"].items():
            for scenario, block in blocks.items():
                steps = block["delay_margin"]["steps"]
                out.setdefault(f"delay margin (periods), {scenario}", {})[controller] = steps
                ratios = [
                    f["objective"] / block["nominal"]["objective"]
                    for factors in block["sensitivity"].values()
                    for f in factors.values()
                    if f is not None
                ]
                key = f"sensitivity: largest J / tuned J, {scenario}"
                out.setdefault(key, {})[controller] = max(ratios, default=None)
    return out


def seeds_markdown(folder: str, by_seed: dict[int, dict[str, dict[str, Any]]]) -> str:
    lines = [f"# gaintune report: {folder}, seeds {', '.join(map(str, by_seed))}", ""]
    figures = list(next(iter(by_seed.values())))
    for figure in figures:
        controllers = list(next(iter(by_seed.values()))[figure])
        lines += [
            f"## {figure}",
            "",
            "| seed | " + " | ".join(controllers) + " |",
            "|---|" + "---|" * len(controllers),
        ]
        for seed, figures_of_seed in by_seed.items():
            row = figures_of_seed.get(figure, {})
            lines.append(f"| {seed} | " + " | ".join(fmt(row.get(c)) for c in controllers) + " |")
        lines.append("")
    return "\n".join(lines)
