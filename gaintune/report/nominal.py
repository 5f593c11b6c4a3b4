"""Paper case 1 (section 4.2, Table 1, Fig. 7-8): the tuned gains on the nominal square
wave and sine; Table 1's t_r, M_p, t_s, e_ss and the tracking errors."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from gaintune.report.case import Context, fmt
from gaintune.report.scenarios import ScenarioCase, controller_entry, evaluate_scenarios

STEP_COLUMNS = (
    ("rise_time_s", "t_r (s)", "{:.3f}"),
    ("overshoot_pct", "M_p (%)", "{:.3f}"),
    ("settling_time_s", "t_s (s)", "{:.3f}"),
    ("steady_state_error_deg", "e_ss (deg)", "{:.5f}"),
)


@dataclass(frozen=True)
class NominalSummary(ScenarioCase):
    def json(self) -> dict[str, Any]:
        return {c: controller_entry(s) for c, s in self.evaluated.per_controller.items()}

    def markdown(self) -> list[str]:
        lines = [
            "## Nominal case (Table 1)",
            "",
            "| controller | scenario | "
            + " | ".join(h for _, h, _ in STEP_COLUMNS)
            + " | max e (deg) | rms e (deg) |",
            "|---|---|" + "---|" * (len(STEP_COLUMNS) + 2),
        ]
        for controller, scenarios in self.evaluated.per_controller.items():
            for scenario, m in scenarios.items():
                cells = [fmt(m[k], p) for k, _, p in STEP_COLUMNS]
                lines.append(
                    f"| {controller} | {scenario} | "
                    + " | ".join(cells)
                    + f" | {fmt(m['max_steady_error_deg'])} | {fmt(m['rms_error_deg'])} |"
                )
        return [*lines, ""]


def evaluate(ctx: Context) -> NominalSummary:
    return NominalSummary(evaluate_scenarios(ctx))
