"""Each engine on synthetic problems with known answers, and exact resumption."""

from __future__ import annotations

import pickle

import numpy as np
import pytest

from gaintune.tuner.optimizers import OPTIMIZERS, OptimizerError, get_optimizer

TARGET = np.array([0.3, 0.7, 0.55])


def sphere(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """f(x) = |x - x*|^2, minimum 0 at x* (inside the unit box)."""
    value = np.sum((points - TARGET) ** 2, axis=1)
    return value, np.column_stack([value, value, value])


def minimise(
    name: str, batch: int, iterations: int, seed: int = 0, options: dict[str, object] | None = None
) -> np.ndarray:
    engine = get_optimizer(name)(["a", "b", "c"], batch, seed, options)
    best, best_value = None, np.inf
    for _ in range(iterations):
        points = engine.ask()
        assert points.shape == (batch, 3)
        assert np.all((points >= 0.0) & (points <= 1.0))
        value, components = sphere(points)
        engine.tell(points, value, components)
        i = int(np.argmin(value))
        if value[i] < best_value:
            best, best_value = points[i], value[i]
    assert best is not None
    return best


@pytest.mark.parametrize(
    ("name", "batch", "iterations", "tolerance", "options"),
    [
        ("pso", 30, 60, 0.02, {}),
        ("pso", 30, 60, 0.05, {"topology": "ring", "k": 5}),
        ("tpe", 16, 12, 0.12, {}),
        ("cmaes", 12, 25, 0.02, {}),
        ("gp", 4, 8, 0.1, {}),
    ],
)
def test_engine_finds_the_known_minimum(
    name: str, batch: int, iterations: int, tolerance: float, options: dict[str, object]
) -> None:
    if name == "gp":
        pytest.importorskip("torch", reason="the gp engine needs PyTorch (gaintune[gp])")
    best = minimise(name, batch, iterations, options=options)
    assert np.max(np.abs(best - TARGET)) < tolerance


def test_nsga2_returns_the_pareto_front_of_a_known_problem() -> None:
    """f = (x0^2 + g, (x0 - 1)^2 + g, g), g = x1^2 + x2^2: Pareto set g = 0, x0 in [0, 1]."""
    engine = get_optimizer("nsga2")(["a", "b", "c"], 24, 0)
    for _ in range(30):
        x = engine.ask()
        g = x[:, 1] ** 2 + x[:, 2] ** 2
        components = np.column_stack([x[:, 0] ** 2 + g, (x[:, 0] - 1) ** 2 + g, g])
        engine.tell(x, components.sum(axis=1), components)
    front = engine.pareto()
    assert len(front) >= 5
    points = np.array([p for p, _ in front])
    assert np.ptp(points[:, 0]) > 0.5  # spread along the trade-off
    # every member is close to the Pareto set in the dimensions that do not trade off
    assert np.median(points[:, 1] ** 2 + points[:, 2] ** 2) < 0.02


@pytest.mark.parametrize("name", ["pso", "tpe", "cmaes", "nsga2"])
def test_state_restores_exactly(name: str) -> None:
    """Interrupt after 4 iterations, restore into a fresh engine: same points as unbroken."""

    def run(stop_at: int | None) -> list[np.ndarray]:
        engine = get_optimizer(name)(["a", "b", "c"], 8, 3)
        asked = []
        for k in range(8):
            if k == stop_at:
                saved = pickle.loads(pickle.dumps(engine.state()))
                engine = get_optimizer(name)(["a", "b", "c"], 8, 3)
                engine.restore(saved)
            points = engine.ask()
            asked.append(points)
            engine.tell(points, *sphere(points))
        return asked

    for a, b in zip(run(None), run(4), strict=True):
        np.testing.assert_array_equal(a, b)


def test_seeds_give_reproducible_and_distinct_swarms() -> None:
    def first(seed: int) -> np.ndarray:
        return get_optimizer("pso")(["a", "b"], 10, seed).ask()

    np.testing.assert_array_equal(first(1), first(1))
    assert not np.array_equal(first(1), first(2))


def test_pso_is_unaffected_by_other_users_of_the_global_rng() -> None:
    a = minimise("pso", 10, 5, seed=4)
    np.random.seed(12345)
    np.random.uniform(size=1000)
    b = minimise("pso", 10, 5, seed=4)
    np.testing.assert_array_equal(a, b)


def test_unknown_engine_and_option_are_refused_by_name() -> None:
    with pytest.raises(OptimizerError, match="optimizers: " + ", ".join(OPTIMIZERS)):
        get_optimizer("annealing")
    with pytest.raises(OptimizerError, match="no option.*inertia"):
        get_optimizer("pso")(["a"], 4, 0, {"inertia": 0.5})
    with pytest.raises(OptimizerError, match="topology"):
        get_optimizer("pso")(["a"], 4, 0, {"topology": "pyramid"})


def test_optuna_trials_are_mirrored_to_a_storage_url(tmp_path: object) -> None:
    """optuna-dashboard can open the study: every told trial is in the database."""
    import optuna

    url = f"sqlite:///{tmp_path}/optuna.db"
    engine = get_optimizer("tpe")(["a", "b", "c"], 4, 0, {"storage": url, "study_name": "mirror"})
    for _ in range(3):
        points = engine.ask()
        engine.tell(points, *sphere(points))
    study = optuna.load_study(study_name="mirror", storage=url)
    assert len(study.trials) == 12
    assert all(t.state == optuna.trial.TrialState.COMPLETE for t in study.trials)
