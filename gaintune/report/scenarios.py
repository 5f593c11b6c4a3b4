"""The cases that evaluate their study's scenarios as they are (nominal, disturbance):
every controller's metrics per scenario, the recorded runs, and each scenario's torque
budget (`sim.feasibility`)."""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

from gaintune.report.case import Context, Figure, Responses
from gaintune.sim.feasibility import torque_budget
from gaintune.sim.runner import SimResult


@dataclass(frozen=True)
class ScenarioRuns:
    per_controller: dict[str, dict[str, dict[str, Any]]]  # controller -> scenario -> metrics
    runs: dict[str, list[SimResult]]  # scenario -> every controller's run
    budgets: dict[str, dict[str, Any]]  # scenario -> torque budget


def evaluate_scenarios(ctx: Context) -> ScenarioRuns:
    per_controller: dict[str, dict[str, dict[str, Any]]] = {
        c: {} for c in ctx.study.spec.controllers
    }
    runs: dict[str, list[SimResult]] = {}
    budgets: dict[str, dict[str, Any]] = {}
    for scenario in ctx.study.scenarios:
        budget = torque_budget(scenario)
        budgets[scenario.name] = {**asdict(budget), "feasible": budget.feasible}
        runs[scenario.name] = ctx.evaluate(scenario)
        for r in runs[scenario.name]:
            per_controller[r.controller][scenario.name] = r.sample()
    return ScenarioRuns(per_controller, runs, budgets)


def controller_entry(scenarios: dict[str, dict[str, Any]]) -> dict[str, Any]:
    """A controller's entry: every scenario's metrics, and the first one's at the top."""
    entry: dict[str, Any] = {"scenarios": scenarios}
    entry.update(next(iter(scenarios.values())))
    return entry


@dataclass(frozen=True)
class ScenarioCase:
    """What the scenario cases share: a figure of the responses per scenario, and the
    torque budgets the report's last table lists."""

    evaluated: ScenarioRuns

    def figures(self) -> list[Figure]:
        return [Responses(name, runs) for name, runs in self.evaluated.runs.items()]

    @property
    def budgets(self) -> dict[str, dict[str, Any]]:
        return self.evaluated.budgets
