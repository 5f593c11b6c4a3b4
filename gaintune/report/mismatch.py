"""Paper case 3 (section 4.2, Fig. 10): b0 swept from 0.1x to 10x under the disturbance
of case 2; the spread (max - min) of each controller's max error."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from gaintune.report.case import Context, Figure, Sweep, fmt
from gaintune.report.sweep import SweepPoint, sweep_entry, sweep_points

# Paper, Fig. 10: how much the max error varies over b0 from 0.1x to 10x (deg)
PAPER_MISMATCH_SPREAD_DEG = {"ladrc": 4.5, "dosmc": 0.1}


@dataclass(frozen=True)
class MismatchSummary:
    controllers: list[str]
    points: list[SweepPoint]

    def json(self) -> dict[str, Any]:
        out = {}
        for controller in self.controllers:
            entry = sweep_entry(controller, self.points)
            errors = entry["max_steady_error_deg"]
            finite = [e for e in errors if e is not None]
            entry["error_spread_deg"] = (
                max(finite) - min(finite) if len(finite) == len(errors) else None
            )
            entry["paper_error_spread_deg"] = PAPER_MISMATCH_SPREAD_DEG.get(controller)
            out[controller] = entry
        return out

    def markdown(self) -> list[str]:
        lines = [
            "## Model mismatch, b0 from 0.1x to 10x (Fig. 10)",
            "",
            "| controller | error spread (deg) | paper (deg) | max error per factor |",
            "|---|---|---|---|",
        ]
        for controller, entry in self.json().items():
            per = ", ".join(
                f"{v:g}x: {fmt(e)}"
                for v, e in zip(entry["values"], entry["max_steady_error_deg"], strict=True)
            )
            lines.append(
                f"| {controller} | {fmt(entry['error_spread_deg'])} | "
                f"{fmt(entry['paper_error_spread_deg'])} | {per} |"
            )
        return [*lines, ""]

    def figures(self) -> list[Figure]:
        entries = self.json()
        return [
            Sweep(
                "mismatch",
                [p.value for p in self.points],
                {c: e["max_steady_error_deg"] for c, e in entries.items()},
                "b0 factor (estimate / nominal)",
                "max tracking error against the b0 estimate",
                log_x=True,
            )
        ]


def evaluate(ctx: Context) -> MismatchSummary:
    return MismatchSummary(list(ctx.study.spec.controllers), sweep_points(ctx))
