"""The margins of a plant field swept at once (the grid in one simulation, each point a
sample on its own plant, then the bisection) equal the walk that runs one point at a
time: the oracle is `sweep_margin` and the sequential probe."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from unittest import mock

import numpy as np
import pytest

from gaintune.sim.scenario import scenario_from_mapping
from gaintune.tuner import robustness
from gaintune.tuner.robustness import (
    geometric_grid,
    scenario_robustness,
    sweep_margin,
    sweep_margin_at_once,
)


def counted(
    survives: Callable[[float], bool], calls: list[int]
) -> Callable[[Sequence[float]], np.ndarray]:
    """`survives` over many points at once, each call's size kept in `calls`."""

    def at_once(points: Sequence[float]) -> np.ndarray:
        calls.append(len(points))
        return np.array([survives(x) for x in points], dtype=bool)

    return at_once


@pytest.mark.parametrize("geometric", [True, False])
@pytest.mark.parametrize("seed", range(6))
def test_the_sweep_at_once_walks_to_the_margin_the_sequential_walk_finds(
    seed: int, geometric: bool
) -> None:
    """Monotone and not: a threshold, and points that work at random (by their value)."""
    rng = np.random.default_rng(seed)
    grid = geometric_grid(1.0, 16.0, True) if geometric else [0.5 * i for i in range(1, 11)]
    threshold = float(rng.uniform(0.8, 20.0))
    salt = int(rng.integers(1 << 30))

    def monotone(x: float) -> bool:
        return x < threshold

    def erratic(x: float) -> bool:
        return hash((salt, x)) % 3 != 0

    for survives in (monotone, erratic):
        calls: list[int] = []
        at_once = counted(survives, calls)
        for refine in (0, 1, 3, 5):
            calls.clear()
            expected = sweep_margin(survives, 1.0, grid, refine, geometric)
            assert sweep_margin_at_once(at_once, 1.0, grid, refine, geometric) == expected
            # the grid at once, then each bisection (none for a margin at the limit)
            bisections = 0 if expected.at_limit else refine
            assert calls == [len(grid)] + [1] * bisections


def test_an_empty_grid_is_a_margin_at_its_limit() -> None:
    margin = sweep_margin_at_once(lambda xs: np.ones(len(xs), dtype=bool), 2.0, [], 3)
    assert margin == sweep_margin(lambda x: True, 2.0, [], 3)


@pytest.mark.parametrize("controller", ["pid", "dosmc"])
def test_margins_swept_at_once_equal_those_of_one_run_a_point(controller: str) -> None:
    """Every margin of a gain set, at once against the sequential probe's (with a payload
    from t = 0.5 s and a delay of one period already in the scenario)."""
    scenario = scenario_from_mapping(
        {
            "name": "margins",
            "duration_s": 1.5,
            "reference": {"kind": "step", "amplitude_rad": 0.1, "start_s": 0.05},
            "control_delay_steps": 1,
            "payload": {"mass_kg": 0.5, "t_s": 0.5},
        }
    )
    at_once = scenario_robustness(scenario, controller, {}).to_dict()
    with mock.patch.object(robustness, "PLANT_PERTURBATIONS", ()):
        one_by_one = scenario_robustness(scenario, controller, {}).to_dict()
    assert at_once == one_by_one
