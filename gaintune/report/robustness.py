"""Not in the paper: the margins of each controller's gains (`tuner.robustness`) on the
study's scenarios, and the paper's claim 3 measured: J with each tuned gain scaled by
0.5 to 2 (a controller "insensitive to its parameters" keeps J flat)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from gaintune.report.case import Context, Figure, Sweep, fmt
from gaintune.sim.controllers import get_controller
from gaintune.tuner.robustness import scenario_robustness
from gaintune.tuner.sensitivity import SENSITIVITY_FACTORS
from gaintune.tuner.space import search_space
from gaintune.tuner.survival import Survival

FACTOR_KEYS = [f"x{f:g}" for f in SENSITIVITY_FACTORS]


@dataclass(frozen=True)
class RobustnessSummary:
    margins: dict[str, dict[str, dict[str, Any]]]  # controller -> scenario -> block

    def json(self) -> dict[str, Any]:
        return self.margins

    def scenarios(self) -> list[str]:
        return list(next(iter(self.margins.values())))

    def markdown(self) -> list[str]:
        from gaintune.report.tables import margin_cells

        lines = [
            "## Robustness of the gains (not in the paper)",
            "",
            "Margins: how far each field can move from the scenario before the gains stop "
            'working (README, "Robustness"); >= marks the end of the sweep.',
            "",
        ]
        for scenario in self.scenarios():
            lines += [
                f"**{scenario}**",
                "",
                "| controller | delay margin | gain low | gain high | b0 low | b0 high | "
                "payload (kg) | SNR floor (dB) |",
                "|---|---|---|---|---|---|---|---|",
            ]
            for controller, blocks in self.margins.items():
                lines.append(
                    f"| {controller} | " + " | ".join(margin_cells(blocks[scenario])) + " |"
                )
            lines.append("")
        lines += [
            "**Sensitivity** (claim 3): J with one tuned gain scaled, relative to the tuned "
            "J (1 = no change), per scenario.",
            "",
            "| controller | scenario | gain | " + " | ".join(FACTOR_KEYS) + " |",
            "|---|---|---|" + "---|" * len(FACTOR_KEYS),
        ]
        for controller, blocks in self.margins.items():
            for scenario, block in blocks.items():
                nominal = block["nominal"]["objective"]
                for gain, factors in block["sensitivity"].items():
                    cells = [
                        fmt(None if f is None else f["objective"] / nominal, "{:.3g}")
                        for f in (factors[k] for k in FACTOR_KEYS)
                    ]
                    lines.append(
                        f"| {controller} | {scenario} | {gain} | " + " | ".join(cells) + " |"
                    )
        return [*lines, ""]

    def figures(self) -> list[Figure]:
        figures: list[Figure] = []
        values = [*SENSITIVITY_FACTORS[:2], 1.0, *SENSITIVITY_FACTORS[2:]]
        for scenario in self.scenarios():
            series: dict[str, list[float | None]] = {}
            for controller, blocks in self.margins.items():
                block = blocks[scenario]
                nominal = block["nominal"]["objective"]
                for gain, factors in block["sensitivity"].items():
                    points = [factors[k] for k in FACTOR_KEYS]
                    relative = [None if p is None else p["objective"] / nominal for p in points]
                    series[f"{controller} {gain}"] = [*relative[:2], 1.0, *relative[2:]]
            figures.append(
                Sweep(
                    f"sensitivity_{scenario}",
                    values,
                    series,
                    "gain scale factor",
                    f"J / tuned J with one gain scaled: {scenario}",
                    log_x=True,
                    ylabel="J / tuned J",
                )
            )
        return figures


def evaluate(ctx: Context) -> RobustnessSummary:
    survival = Survival(**ctx.study.spec.survival.model_dump())
    margins: dict[str, dict[str, dict[str, Any]]] = {}
    for controller in ctx.controllers:
        overrides = ctx.study.spec.search_space.get(controller, {})
        tuned = search_space(get_controller(controller), overrides).names
        margins[controller] = {
            sc.name: scenario_robustness(
                sc,
                controller,
                ctx.case_gains(controller),
                survival=survival,
                weights=ctx.weights,
                tuned=tuned,
            ).to_dict()
            for sc in ctx.study.scenarios
        }
    return RobustnessSummary(margins)
