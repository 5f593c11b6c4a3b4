"""The best gains of a run, measured at its end: on the held-out scenarios, their
margins per scenario, the Pareto front by name and unit, and a per-joint run's metrics
as its best-gain file reproduces them."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from gaintune.sim.objective import ObjectiveWeights
from gaintune.sim.robot import joint_name
from gaintune.sim.scenario import Scenario
from gaintune.tuner.evaluate import Evaluator
from gaintune.tuner.robustness import scenario_robustness
from gaintune.tuner.space import SearchSpace
from gaintune.tuner.spec import TuneSpec

PerJointGains = dict[str, dict[str, float]]


@dataclass(frozen=True, kw_only=True)
class Validation:
    """The best gains on the held-out scenarios: their J, aggregated as the run's, and
    each scenario's metrics. As a mapping (`asdict`): the best-gain file's and a job
    result's `validation`."""

    objective: float
    scenarios: dict[str, dict[str, Any]]


def validation_of(spec: TuneSpec, space: SearchSpace, best_row: np.ndarray) -> Validation:
    """The best gains on the held-out scenarios (`spec.validation`)."""
    held_out = Evaluator(
        space=space,
        scenarios=spec.validation,
        weights=spec.weights,
        aggregate=spec.aggregate,
        cvar_fraction=spec.cvar_fraction,
    )
    scored = held_out.simulate_all(best_row[None, :])
    per_scenario = np.column_stack([r.objective for r in scored])
    return Validation(
        objective=float(held_out.aggregated(per_scenario)[0]),
        scenarios={r.scenario.name: r.sample(0) for r in scored},
    )


def margins_of(
    spec: TuneSpec,
    measured: Sequence[Scenario],
    space: SearchSpace,
    best_row: np.ndarray,
    per_joint: PerJointGains | None,
) -> dict[str, Any]:
    """The best gains' margins on each measured scenario, the sensitivity table scaling
    the gains the run tuned."""
    tuned = list(dict.fromkeys(d.gain.name for d in space.dimensions))
    return {
        sc.name: scenario_robustness(
            sc,
            spec.controller,
            gains_at(space, best_row, sc, per_joint),
            survival=spec.survival,
            weights=spec.weights,
            tuned=tuned,
        ).to_dict()
        for sc in measured
    }


def pareto_of(
    space: SearchSpace, weights: ObjectiveWeights, points: list[tuple[np.ndarray, np.ndarray]]
) -> list[dict[str, Any]]:
    """The optimiser's Pareto front: each point's gains by name and its three normalised
    objectives back in their units."""
    w = weights
    pareto = []
    for unit, values in points:
        pareto.append(
            {
                "gains": gains_of(space, space.to_gains(unit[None, :])[0]),
                "rise_time_s": float(values[0] * w.rise_time_scale_s),
                "overshoot_pct": float(values[1] * w.overshoot_scale_pct),
                "steady_state_error_deg": float(values[2] * w.steady_state_error_scale_deg),
            }
        )
    return pareto


def pinned_metrics(
    held: TuneSpec, per_joint: PerJointGains, metrics: dict[str, dict[str, Any]]
) -> dict[str, dict[str, Any]]:
    """A per-joint run's metrics as its best-gain file reproduces them: each scenario of
    the held run (its joint simulated, the others at their gains) with the joint's gains;
    the objective there is that joint's J (the run's is the mean over joints)."""
    from gaintune.sim.runner import simulate

    rerun = {
        sc.name: simulate(
            sc, held.controller, per_joint[joint_name(sc.robot, sc.joint)], weights=held.weights
        ).sample(0)
        for sc in held.scenarios
    }
    assert set(rerun) == set(metrics)
    return rerun


def gains_at(
    space: SearchSpace,
    row: np.ndarray,
    scenario: Scenario,
    per_joint: PerJointGains | None,
) -> dict[str, float]:
    """The gains by name that drive a scenario's joint: the one gain set, or in a
    per-joint space that joint's own."""
    if per_joint is None:
        return space.gains_dict(row)
    return per_joint[joint_name(scenario.robot, scenario.joint)]


def gains_of(space: SearchSpace, row: np.ndarray) -> dict[str, Any]:
    """A gain set by name, per joint in a per-joint space."""
    return space.joint_gains_dict(row) if space.joints else space.gains_dict(row)
