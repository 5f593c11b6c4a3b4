"""Paper case 2 (section 4.2, Fig. 9): the nominal gains under d1 + d2 + d3; the
steady-state max tracking error against the paper's."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from gaintune.report.case import Context, fmt, worst
from gaintune.report.scenarios import ScenarioCase, controller_entry, evaluate_scenarios

# Paper, section 4.2: the steady-state max tracking error of joint 3 under d1 + d2 + d3 (deg)
PAPER_DISTURBANCE_MAX_ERROR_DEG = {"pid": 1.43, "ladrc": 0.65, "smc": 0.054, "dosmc": 0.011}


@dataclass(frozen=True)
class DisturbanceSummary(ScenarioCase):
    def json(self) -> dict[str, Any]:
        out = {}
        for controller, scenarios in self.evaluated.per_controller.items():
            entry = controller_entry(scenarios)
            entry["max_steady_error_deg"] = worst(
                [m["max_steady_error_deg"] for m in scenarios.values()]
            )
            entry["paper_max_steady_error_deg"] = PAPER_DISTURBANCE_MAX_ERROR_DEG.get(controller)
            out[controller] = entry
        return out

    def markdown(self) -> list[str]:
        lines = [
            "## Disturbance case d1 + d2 + d3 (Fig. 9)",
            "",
            "| controller | max steady error (deg) | paper (deg) | per scenario |",
            "|---|---|---|---|",
        ]
        for controller, entry in self.json().items():
            per = ", ".join(
                f"{s}: {fmt(m['max_steady_error_deg'])}" for s, m in entry["scenarios"].items()
            )
            lines.append(
                f"| {controller} | {fmt(entry['max_steady_error_deg'])} | "
                f"{fmt(entry['paper_max_steady_error_deg'])} | {per} |"
            )
        return [*lines, ""]


def evaluate(ctx: Context) -> DisturbanceSummary:
    return DisturbanceSummary(evaluate_scenarios(ctx))
