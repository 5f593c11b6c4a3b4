"""Not in the paper: the disturbance step with 0, 1, 2 ... control periods between the
command and the actuator; how much margin the tuned gains leave."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from gaintune.report.case import Context, Figure, Sweep, fmt
from gaintune.report.sweep import SweepPoint, sweep_entry, sweep_points


@dataclass(frozen=True)
class DelaySummary:
    controllers: list[str]
    points: list[SweepPoint]

    def json(self) -> dict[str, Any]:
        return {c: sweep_entry(c, self.points) for c in self.controllers}

    def markdown(self) -> list[str]:
        steps = [p.value for p in self.points]
        lines = [
            "## Actuation delay (not in the paper)",
            "",
            "The same gains with whole control periods between the command and the "
            "actuator: max steady error (deg) and the torque's total variation (Nm).",
            "",
            "| controller | " + " | ".join(f"{v:g} steps" for v in steps) + " |",
            "|---|" + "---|" * len(steps),
        ]
        for controller, entry in self.json().items():
            cells = [
                f"{fmt(e)} ({fmt(tv, '{:.0f}')})" if ok else "diverged"
                for e, tv, ok in zip(
                    entry["max_steady_error_deg"],
                    entry["chattering_nm"],
                    entry["success"],
                    strict=True,
                )
            ]
            lines.append(f"| {controller} | " + " | ".join(cells) + " |")
        return [*lines, ""]

    def figures(self) -> list[Figure]:
        return [
            Sweep(
                "delay",
                [p.value for p in self.points],
                {c: e["max_steady_error_deg"] for c, e in self.json().items()},
                "delay between command and actuator (control periods)",
                "max tracking error against actuation delay",
            )
        ]


def evaluate(ctx: Context) -> DelaySummary:
    return DelaySummary(list(ctx.study.spec.controllers), sweep_points(ctx))
