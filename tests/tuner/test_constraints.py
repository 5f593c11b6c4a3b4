"""Hard constraints: a feasible candidate beats every infeasible one in every engine, the
constraint checks agree with the measured margins, and validation scenarios never reach
the optimiser."""

from __future__ import annotations

from collections import Counter
from typing import Any

import numpy as np
import pytest

import gaintune.tuner.evaluate
import gaintune.tuner.executor
from gaintune.tuner.constraints import INFEASIBLE, ranked
from gaintune.tuner.optimizers import get_optimizer
from gaintune.tuner.study import StudyError
from gaintune.tuner.tuning import run_tuning
from tests.tuner.test_tuning import tiny

ENGINES = ["pso", "tpe", "cmaes", "gp", "nsga2"]


def constrained_sphere(points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """f = |x|^2, minimum at 0, but only x0 >= 0.6 is allowed: violation 0.6 - x0."""
    value = np.sum(points**2, axis=1)
    violation = np.maximum(0.6 - points[:, 0], 0.0)
    return value, np.column_stack([value, points[:, 1], points[:, 2]]), violation


def test_ranking_puts_every_feasible_candidate_first() -> None:
    objective = np.array([1e6 * 1.9, 0.1, 3.0, 0.01])  # a failed run, and good ones
    violation = np.array([0.0, 0.5, 0.0, 2.0])
    order = np.argsort(ranked(objective, violation))
    assert order.tolist() == [2, 0, 1, 3]  # feasible by J, then infeasible by violation
    assert ranked(objective, violation)[1] == INFEASIBLE + 0.5


@pytest.mark.parametrize("name", ENGINES)
def test_each_engine_prefers_a_feasible_candidate(name: str) -> None:
    if name == "gp":
        pytest.importorskip("torch", reason="the gp engine needs PyTorch (gaintune[gp])")
    engine = get_optimizer(name)(["a", "b", "c"], 16 if name != "gp" else 4, 3, constrained=True)
    best_value, best_point = np.inf, None
    violations: list[float] = []
    for _ in range(8):
        points = engine.ask()
        value, components, violation = constrained_sphere(points)
        violations.extend(violation.tolist())
        scored = ranked(value, violation)
        engine.tell(points, scored, components, violation)
        i = int(np.argmin(scored))
        if scored[i] < best_value:
            best_value, best_point = scored[i], points[i]
    assert best_point is not None and best_point[0] >= 0.6  # the loop's own best is feasible
    if name == "pso":
        assert engine.swarm.best_pos[0] >= 0.6  # pyswarms' global best too
    elif name == "nsga2":
        front = engine.pareto()
        assert front and all(point[0] >= 0.6 for point, _ in front)
        trials = engine.study.get_trials()
        # Optuna holds each trial's violation, which its constrained domination reads
        assert any(t.constraints["violation"] > 0 for t in trials)
        assert all(t.constraints["violation"] == v for t, v in zip(trials, violations, strict=True))
    else:
        assert engine.study.best_trial.params["a"] >= 0.6


def test_a_delay_margin_constraint_holds_on_the_tuned_gains() -> None:
    """Unconstrained, PSO's PID on the tiny study keeps no delay margin of 2 periods;
    constrained, the result says it holds, and the measured margins agree."""
    budget = {"name": "pso", "particles": 10, "iterations": 6}
    free = run_tuning(tiny(optimizer=budget).tune_spec("pid"))
    bound = {"delay_margin_steps": {"min": 2}}
    held = run_tuning(tiny(optimizer=budget, constraints=bound).tune_spec("pid"))
    assert free.constraints is None and free.robustness is not None
    assert any(entry["delay_margin"]["steps"] < 2 for entry in free.robustness.values()), (
        "the unconstrained gains already keep 2 periods: the test would not show anything"
    )
    assert held.constraints is not None and held.constraints.satisfied
    assert held.constraints.violation == 0.0
    assert held.robustness is not None
    for entry in held.robustness.values():
        assert entry["delay_margin"]["steps"] >= 2
    assert held.best_objective < INFEASIBLE


def test_an_impossible_constraint_reports_the_miss() -> None:
    budget = {"name": "pso", "particles": 4, "iterations": 2}
    result = run_tuning(
        tiny(
            optimizer=budget, constraints={"overshoot_pct": {"max": -1.0}}, robustness=False
        ).tune_spec("pid")
    )
    assert result.constraints is not None and not result.constraints.satisfied
    assert result.constraints.violation > 0
    assert result.best_objective >= INFEASIBLE
    assert set(result.constraints.misses["overshoot_pct"]) == {"step", "disturbed"}


@pytest.mark.parametrize(
    ("constraints", "message"),
    [
        ({"delay_margin_steps": {"max": 2}}, "delay_margin_steps: a margin takes min only"),
        ({"no_such_metric": {"max": 1}}, "no_such_metric: not a metric or margin"),
        ({"saturated_fraction": {}}, "give min, max or both"),
    ],
)
def test_bad_constraints_name_the_constraint(constraints: dict[str, Any], message: str) -> None:
    with pytest.raises(StudyError, match=message):
        tiny(constraints=constraints)


def test_validation_scenarios_never_reach_the_optimiser(monkeypatch: pytest.MonkeyPatch) -> None:
    calls: Counter[str] = Counter()
    real = gaintune.tuner.evaluate.simulate

    def counting(scenario: Any, *args: Any, **kwargs: Any) -> Any:
        calls[scenario.name] += 1
        return real(scenario, *args, **kwargs)

    real_each = gaintune.tuner.executor.simulate_each

    def counting_each(scenarios: Any, *args: Any, **kwargs: Any) -> Any:
        calls.update(scenario.name for scenario in scenarios)
        return real_each(scenarios, *args, **kwargs)

    monkeypatch.setattr(gaintune.tuner.evaluate, "simulate", counting)  # the best gains, held out
    monkeypatch.setattr(gaintune.tuner.executor, "simulate_each", counting_each)  # the chunks
    study = tiny(
        optimizer={"name": "pso", "particles": 4, "iterations": 3},
        validation=[{"name": "held-out", "duration_s": 1.0, "control_delay_steps": 1}],
        robustness=False,
    )
    result = run_tuning(study.tune_spec("pid"))
    # every training scenario: once per iteration, once to score the best gains
    assert calls["step"] == calls["disturbed"] == 3 + 1
    assert calls["held-out"] == 1  # scored once, on the best gains, after the search
    assert result.validation is not None
    assert set(result.validation.scenarios) == {"held-out"}
    assert result.validation.objective == result.validation.scenarios["held-out"]["objective"]


def test_the_margins_phase_is_announced() -> None:
    phases: list[str] = []
    study = tiny(optimizer={"name": "pso", "particles": 2, "iterations": 1})
    result = run_tuning(study.tune_spec("pid"), on_phase=phases.append)
    assert phases == ["measuring the best gains' margins on 2 scenario(s)"]
    assert result.robustness is not None and result.robustness_seconds > 0.0
