"""report.md and report.json of a finished report: each case's section in `CASES` order,
then the torque budget of every scenario and the gains."""

from __future__ import annotations

from typing import Any

from gaintune.report import Report


def markdown(report: Report, folder: str) -> str:
    lines = [f"# gaintune report: {folder}", ""]
    for summary in report.summaries.values():
        lines += summary.markdown()
    lines += budget_section(report.torque_budgets)
    lines += ["", "## Gains", ""]
    for controller, gains in report.gains.items():
        lines.append(f"- {controller}: " + ", ".join(f"{k} = {v:.6g}" for k, v in gains.items()))
    return "\n".join(lines) + "\n"


def budget_section(budgets: dict[str, dict[str, Any]]) -> list[str]:
    lines = [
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
    for scenario, b in budgets.items():
        deliverable = b["torque_limit_nm"] * b["actuator_dc_gain"]
        lines.append(
            f"| {scenario} | {b['peak_command_nm']:.1f} | {b['peak_friction_and_d1_nm']:.1f} "
            f"| {deliverable:.2f} | {b['torque_limit_nm']:.0f} | "
            f"{100 * b['time_above_limit_fraction']:.1f} % | "
            f"{'yes' if b['feasible'] else 'no'} |"
        )
    return lines


def json_document(report: Report, provenance: dict[str, Any]) -> dict[str, Any]:
    return {
        "gains": report.gains,
        **report.cases,
        "torque_budget": report.torque_budgets,
        "provenance": provenance,
    }
