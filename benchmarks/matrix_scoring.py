"""One tuning iteration's scoring of a robust study's matrix: a kernel call per scenario
(what the tuner did before `sim.grouped`) against a call per group of plants.

    python -m benchmarks.matrix_scoring [--json] [--candidates N] [--repeats N]

The scenarios of `studies/examples/robust_matrix.yaml` (the paper's disturbance step
drawn 64 times over inertia error, payload, Coulomb friction, actuator gain and eight
noise realisations: eight groups of plants), each of the study's controllers' default
gains spread by +-20 % over N candidates (the gains a study tunes by default; the others
at their defaults, as in a tuning job). The two ways alternate in one process, warm, best of
`--repeats`; `identical` says whether every objective and metric is the same to the bit.
Then the same with the study's constraint, a delay margin of 2 periods (two more runs a
scenario): a run per scenario and check point (a `Probe` per scenario, as before) against
the tuner's chunk (`score_chunk`: every check point of every scenario grouped too).
"""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
STUDY = ROOT / "studies" / "examples" / "robust_matrix.yaml"
CONTROLLERS = ("pid", "smc", "ladrc", "dosmc")  # the study's


def timed(run: Callable[[], Any]) -> tuple[float, Any]:
    start = time.perf_counter()
    out = run()
    return time.perf_counter() - start, out


def identical(alone: list[Any], grouped: list[Any]) -> bool:
    for a, b in zip(alone, grouped, strict=True):
        if not np.array_equal(a.objective, b.objective, equal_nan=True):
            return False
        for key, values in a.metrics.items():
            if not np.array_equal(values, b.metrics[key], equal_nan=True):
                return False
    return True


def measure(controller: str, candidates: int, repeats: int) -> dict[str, Any]:
    from gaintune.sim.controllers import get_controller
    from gaintune.sim.grouped import plant_groups, simulate_each
    from gaintune.sim.runner import simulate
    from gaintune.tuner.study import load_study

    scenarios = load_study(STUDY).scenarios
    spec = get_controller(controller)
    defaults = spec.gain_matrix(None)
    spread = np.random.default_rng(0).uniform(0.8, 1.2, size=(candidates, defaults.shape[1]))
    tuned = np.array([gain.tune for gain in spec.gains])  # the others stay at their defaults
    gains = defaults * np.where(tuned, spread, 1.0)
    simulate_each(scenarios[:2], spec, gains)  # load the kernel
    per_scenario: list[float] = []
    grouped: list[float] = []
    alone_out: list[Any] = []
    grouped_out: list[Any] = []
    for _ in range(repeats):  # alternating, so that a drift of the machine hits both
        seconds, alone_out = timed(lambda: [simulate(sc, spec, gains) for sc in scenarios])
        per_scenario.append(seconds)
        seconds, grouped_out = timed(lambda: simulate_each(scenarios, spec, gains))
        grouped.append(seconds)
    margins = with_margins(spec, scenarios, gains, repeats)
    return {
        "controller": controller,
        "scenarios": len(scenarios),
        "groups": len(plant_groups(scenarios)),
        "candidates": candidates,
        "per_scenario_seconds": round(min(per_scenario), 4),
        "grouped_seconds": round(min(grouped), 4),
        "speedup": round(min(per_scenario) / min(grouped), 2),
        "identical": identical(alone_out, grouped_out),
        **margins,
    }


def with_margins(spec: Any, scenarios: Any, gains: np.ndarray, repeats: int) -> dict[str, Any]:
    """An iteration's scores with the delay margin: scenario by scenario, a run per check
    point, against `score_chunk`."""
    from gaintune.sim.objective import ObjectiveWeights
    from gaintune.sim.runner import simulate
    from gaintune.tuner.constraints import Bound, constraint_list, margin_points
    from gaintune.tuner.executor import score_chunk
    from gaintune.tuner.probe import PERTURBATIONS, Probe
    from gaintune.tuner.survival import Survival

    (margin,) = constraint_list({"delay_margin_steps": Bound(min=2)})
    weights, survival = ObjectiveWeights(), Survival()

    def one_by_one() -> list[tuple[np.ndarray, np.ndarray]]:
        out = []
        for scenario in scenarios:
            result = simulate(scenario, spec, gains, weights=weights)
            probe, miss = Probe.of(result, survival), np.zeros(gains.shape[0])
            for x in margin_points(margin, scenario):
                miss = miss + probe.shortfall_at(PERTURBATIONS["delay"], x)
            out.append((result.objective, miss))
        return out

    def chunk() -> list[tuple[np.ndarray, np.ndarray]]:
        scores = score_chunk(
            spec, scenarios, gains, weights=weights, constraints=(margin,), survival=survival
        )
        return [(s.objective, s.misses[margin.name]) for s in scores]

    before: list[float] = []
    after: list[float] = []
    for _ in range(repeats):
        seconds, old = timed(one_by_one)
        before.append(seconds)
        seconds, new = timed(chunk)
        after.append(seconds)
    same = all(
        np.array_equal(a, c, equal_nan=True) and np.array_equal(b, d)
        for (a, b), (c, d) in zip(old, new, strict=True)
    )
    return {
        "margins_per_point_seconds": round(min(before), 4),
        "margins_grouped_seconds": round(min(after), 4),
        "margins_speedup": round(min(before) / min(after), 2),
        "margins_identical": same,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--candidates", type=int, default=30)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    rows = [measure(name, args.candidates, args.repeats) for name in CONTROLLERS]
    if args.json:
        print(json.dumps(rows, indent=2))
        return
    for row in rows:
        print(
            f"{row['controller']:<9} {row['scenarios']} scenarios in {row['groups']} groups, "
            f"{row['candidates']} candidates: a call per scenario "
            f"{row['per_scenario_seconds']:.3f} s, per group {row['grouped_seconds']:.3f} s "
            f"({row['speedup']:.2f}x), identical: {row['identical']}; with the delay margin "
            f"{row['margins_per_point_seconds']:.3f} s against "
            f"{row['margins_grouped_seconds']:.3f} s "
            f"({row['margins_speedup']:.2f}x), identical: {row['margins_identical']}"
        )


if __name__ == "__main__":
    main()
