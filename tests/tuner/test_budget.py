"""The job's cost in physics steps (`tuner.budget`) against what a run computes: every
closed loop of the joint mode counted where it is simulated (`sim.runner.run_joint`:
candidates x physics steps of one run)."""

from __future__ import annotations

from typing import Any

import pytest

import gaintune.sim.runner
from gaintune.sim.scenario import Scenario
from gaintune.tuner.budget import job_cost, scenario_steps
from gaintune.tuner.constraints import Constraint
from gaintune.tuner.spec import TuneSpec
from gaintune.tuner.tuning import run_tuning

SCENARIO = Scenario(name="short", duration_s=0.3, noise=None)
VARIANTS: dict[str, dict[str, Any]] = {
    "plain": {},
    "a margin constraint": {"constraints": (Constraint("delay_margin_steps", 1.0, None),)},
    "a held-out scenario": {"validation": (SCENARIO.replace(name="held-out"),)},
}


def _counted(monkeypatch: pytest.MonkeyPatch, spec: TuneSpec) -> int:
    """The physics steps the run simulated."""
    steps: list[int] = []
    real = gaintune.sim.runner.run_joint

    def counting(
        controller: Any, matrix: Any, scenario: Scenario, recorded: Any, **plants: Any
    ) -> Any:
        steps.append(matrix.shape[0] * scenario_steps(scenario))
        return real(controller, matrix, scenario, recorded, **plants)

    monkeypatch.setattr(gaintune.sim.runner, "run_joint", counting)
    run_tuning(spec)
    return sum(steps)


@pytest.mark.parametrize("variant", list(VARIANTS))
def test_the_budget_is_what_a_run_computes(monkeypatch: pytest.MonkeyPatch, variant: str) -> None:
    spec = TuneSpec("pid", (SCENARIO,), particles=3, iterations=2, **VARIANTS[variant])
    assert _counted(monkeypatch, spec) == job_cost(spec).total


def test_the_robustness_term_bounds_the_margin_sweeps(monkeypatch: pytest.MonkeyPatch) -> None:
    spec = TuneSpec("pid", (SCENARIO,), particles=3, iterations=2, robustness=True)
    cost = job_cost(spec)
    counted = _counted(monkeypatch, spec)
    assert counted <= cost.total
    # the sweeps stop early where a margin is found, the bound walks every grid
    assert counted - cost.tuning > 0.5 * cost.robustness
