"""A matrix of scenarios scored in a kernel call per group of plants (`sim.grouped`) gives
each scenario exactly what `simulate` gives it alone: every field of every result, to the
bit, for groups of plants, for scenarios that cannot share a call, through the tuner's
chunks (`score_chunk`), and for the margin constraints' check points (against a `Probe`
that runs them one by one)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from gaintune.sim.controllers import get_controller
from gaintune.sim.grouped import plant_groups, simulate_each
from gaintune.sim.objective import ObjectiveWeights
from gaintune.sim.result import SimResult
from gaintune.sim.runner import simulate
from gaintune.sim.scenario import Scenario, load_scenario
from gaintune.tuner.constraints import (
    MARGINS,
    Bound,
    constraint_list,
    constraint_misses,
    margin_points,
)
from gaintune.tuner.executor import score_chunk
from gaintune.tuner.probe import PERTURBATIONS, Probe
from gaintune.tuner.survival import Survival
from tests.conftest import SCENARIOS

CANDIDATES = 5


def disturbance(**changes: object) -> Scenario:
    """The paper's disturbance step, short enough to be quick and long enough to take up
    its payload (at 0.6 s here) and meet d1 (from 0.3 s)."""
    base = load_scenario(SCENARIOS / "paper_disturbance_step.yaml")
    payload = {"mass_kg": 2.0, "t_s": 0.6, "frame": "tool0"}
    assert base.external_disturbance is not None
    disturbance = {**base.external_disturbance.model_dump(), "t0_s": 0.3, "t1_s": 0.3}
    defaults = {"duration_s": 1.0, "payload": payload, "external_disturbance": disturbance}
    return base.replace(**{**defaults, **changes})


def matrix() -> tuple[list[Scenario], list[list[int]]]:
    """Plants drawn as a robust study draws them, two noise realisations (two groups), a
    longer run and an arm-mode one that share with nobody; and the expected groups."""
    scenarios = [
        disturbance(name="m0"),
        disturbance(name="m1", inertia_mismatch=1.7, actuator_gain=0.9),
        disturbance(name="m2", payload={"mass_kg": 0.5, "t_s": 0.6, "frame": "tool0"}),
        disturbance(name="other-noise", noise={"position_snr_db": 124, "seed": 1}),
        disturbance(name="m3", friction={"coulomb_nm": 3.5, "feedforward_fraction": 0.0}),
        disturbance(name="longer", duration_s=1.2),
        disturbance(name="m4", control_delay_steps=3, inertia_scale=1.2),
        disturbance(name="noise-2", noise={"position_snr_db": 124, "seed": 1}, actuator_gain=1.1),
        disturbance(name="arm", mode="arm", joints=["elbow_joint"], duration_s=0.3),
    ]
    return scenarios, [[0, 1, 2, 4, 6], [3, 7], [5], [8]]


def same(a: np.ndarray, b: np.ndarray) -> bool:
    """Equal to the bit, NaN where NaN, and of one dtype."""
    floats = a.dtype.kind in "fc"
    return a.dtype == b.dtype and np.array_equal(a, b, equal_nan=floats)


def assert_same(alone: SimResult, grouped: SimResult) -> None:
    for field in dataclasses.fields(SimResult):
        a, b = getattr(alone, field.name), getattr(grouped, field.name)
        if isinstance(a, np.ndarray):
            assert same(a, b), field.name
        elif isinstance(a, dict):
            assert a.keys() == b.keys(), field.name
            for key in a:
                if isinstance(a[key], SimResult):  # arm mode: each joint's own result
                    assert_same(a[key], b[key])
                else:
                    assert same(a[key], b[key]), (field.name, key)
        else:
            assert a == b, field.name


@pytest.mark.parametrize("controller", ["pid", "dosmc"])
def test_each_scenario_of_a_matrix_gets_what_it_gets_alone(controller: str) -> None:
    scenarios, groups = matrix()
    assert plant_groups(scenarios) == groups
    spec = get_controller(controller)
    rng = np.random.default_rng(3)
    gains = spec.gain_matrix(None) * rng.uniform(0.5, 1.5, size=(CANDIDATES, len(spec.gains)))
    grouped = simulate_each(scenarios, spec, gains)
    for scenario, result in zip(scenarios, grouped, strict=True):
        assert result.scenario is scenario
        assert_same(simulate(scenario, spec, gains), result)


def test_a_chunk_of_a_matrix_scores_as_scenario_by_scenario() -> None:
    """The tuner's chunk: objectives, metrics and each margin constraint's misses."""
    scenarios, _ = matrix()
    joint = scenarios[:8]
    spec = get_controller("pid")
    gains = spec.gain_matrix(None) * np.linspace(0.6, 1.6, CANDIDATES)[:, None]
    bounds = {"delay_margin_steps": Bound(min=2), "overshoot_pct": Bound(max=5.0)}
    constraints = constraint_list(bounds)
    weights = ObjectiveWeights()
    together = score_chunk(
        spec, joint, gains, weights=weights, constraints=constraints, survival=Survival()
    )
    for scenario, score in zip(joint, together, strict=True):
        (alone,) = score_chunk(
            spec, [scenario], gains, weights=weights, constraints=constraints, survival=Survival()
        )
        assert same(score.objective, alone.objective)
        for key in alone.metrics:
            assert same(score.metrics[key], alone.metrics[key]), key
        assert score.misses.keys() == alone.misses.keys()
        for name in alone.misses:
            assert same(score.misses[name], alone.misses[name]), name


def test_the_margins_of_a_matrix_are_the_probes_point_by_point() -> None:
    """Every margin check point of every scenario simulated together gives, per scenario,
    the sum of a `Probe`'s shortfalls at its points (one run a point): delay, actuator
    gain, inertia mismatch, payload and noise-floor margins."""
    scenarios, _ = matrix()
    spec = get_controller("dosmc")
    gains = spec.gain_matrix(None) * np.linspace(0.5, 1.8, CANDIDATES)[:, None]
    results = [simulate(sc, spec, gains) for sc in scenarios]
    bounds = {
        "delay_margin_steps": Bound(min=3),
        "gain_margin_low": Bound(max=0.6),
        "inertia_mismatch_high": Bound(min=1.8),
        "payload_kg": Bound(min=1.0),
        "noise_floor_snr_db": Bound(max=90.0),  # not a plant field: a run of its own
    }
    constraints = constraint_list(bounds)
    survival = Survival()
    together = constraint_misses(constraints, results, survival)
    some_miss = False
    for result, missed in zip(results, together, strict=True):
        probe = Probe.of(result, survival)
        for constraint in constraints:
            perturbation = PERTURBATIONS[MARGINS[constraint.name][0]]
            alone = np.zeros(CANDIDATES)
            for x in margin_points(constraint, result.scenario):
                alone = alone + probe.shortfall_at(perturbation, x)
            assert same(missed[constraint.name], alone), (result.scenario.name, constraint.name)
            some_miss |= bool((alone > 0).any())
    assert some_miss  # the bounds are tight enough that some candidates fall short
