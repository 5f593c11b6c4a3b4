"""One tuning iteration's scoring of a robust study's matrix: a kernel call per scenario
(what the tuner did before `sim.grouped`) against a call per group of plants.

    python -m benchmarks.matrix_scoring [--json] [--candidates N] [--repeats N]

The scenarios of `studies/examples/robust_matrix.yaml` (the paper's disturbance step
drawn 64 times over inertia error, payload, Coulomb friction, actuator gain and eight
noise realisations: eight groups of plants), each of the study's controllers' default
gains spread by +-20 % over N candidates. The two ways alternate in one process, warm, best of
`--repeats`; `identical` says whether every objective and metric is the same to the bit.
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
    gains = defaults * spread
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
    return {
        "controller": controller,
        "scenarios": len(scenarios),
        "groups": len(plant_groups(scenarios)),
        "candidates": candidates,
        "per_scenario_seconds": round(min(per_scenario), 4),
        "grouped_seconds": round(min(grouped), 4),
        "speedup": round(min(per_scenario) / min(grouped), 2),
        "identical": identical(alone_out, grouped_out),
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
            f"({row['speedup']:.2f}x), identical: {row['identical']}"
        )


if __name__ == "__main__":
    main()
