"""Control-steps per second of the DOSMC joint loop, against a plain Python loop.

    python benchmarks/sim_throughput.py [--json] [--batches 1 64 1024 4096]

Each batch size runs in a fresh process (so `peak_rss_mb` is that run's own peak), on a
4 s scenario of the paper's nominal case with one physics sub-step. The baseline is the
same loop in plain Python (`benchmarks/_python_loop.py`), measured in the same run; the
benchmark also checks that both compute the same trajectory.
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from sim.controllers import get_controller  # noqa: E402
from sim.runner import plant_of, simulate  # noqa: E402
from sim.scenario import Scenario, load_scenario  # noqa: E402

SCENARIO = ROOT / "studies" / "scenarios" / "paper_nominal_square.yaml"


def scenario() -> Scenario:
    return load_scenario(SCENARIO).replace(duration_s=4.0, physics_substeps=1)


def default_gains(batch: int) -> np.ndarray:
    spec = get_controller("dosmc")
    rng = np.random.default_rng(0)
    gains = np.tile([g.default for g in spec.gains], (batch, 1))
    tuned = [j for j, g in enumerate(spec.gains) if g.tune]
    gains[:, tuned] *= rng.uniform(0.8, 1.25, (batch, len(tuned)))  # distinct samples
    return gains


def measure_batch(batch: int, min_seconds: float = 1.0) -> dict[str, float]:
    """Steps per second of `simulate` (kernel + metrics) at one batch size; warm first."""
    sc = scenario()
    gains = default_gains(batch)
    simulate(sc, "dosmc", gains)  # compile or load the cache, build the plant
    runs, elapsed = 0, 0.0
    best = float("inf")
    while elapsed < min_seconds or runs < 3:
        start = time.perf_counter()
        simulate(sc, "dosmc", gains)
        took = time.perf_counter() - start
        best = min(best, took)
        elapsed += took
        runs += 1
    peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    return {"batch": batch, "steps_per_s": batch * sc.n_steps / best, "peak_rss_mb": peak_mb}


def measure_baseline(seconds_of_sim: float = 1.0) -> tuple[float, float]:
    """Steps per second of the plain Python loop, and its max difference to the kernel."""
    from benchmarks._python_loop import run_dosmc
    from sim.controllers import dosmc

    sc = scenario().replace(duration_s=seconds_of_sim)
    plant = plant_of(sc)
    gains = default_gains(1)
    params = dosmc.prepare(get_controller("dosmc").columns(gains), sc.step_s)
    start = time.perf_counter()
    positions = run_dosmc(plant, params[0], sc.step_s)
    took = time.perf_counter() - start
    compiled = simulate(sc, "dosmc", gains).position_rad[0]
    difference = float(np.max(np.abs(np.asarray(positions) - compiled)))
    return sc.n_steps / took, difference


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--json", action="store_true", help="print JSON rows")
    parser.add_argument("--batches", type=int, nargs="+", default=[1, 64, 1024, 4096])
    parser.add_argument("--one", type=int, help=argparse.SUPPRESS)  # child process
    args = parser.parse_args()
    if args.one is not None:
        print(json.dumps(measure_batch(args.one)))
        return
    baseline, difference = measure_baseline()
    rows = []
    for batch in args.batches:
        child = subprocess.run(
            [sys.executable, __file__, "--one", str(batch)],
            check=True,
            capture_output=True,
            text=True,
        )
        row = json.loads(child.stdout.strip().splitlines()[-1])
        row["baseline_steps_per_s"] = baseline
        row["ratio"] = row["steps_per_s"] / baseline
        row["baseline_max_difference_rad"] = difference
        rows.append(row)
    if args.json:
        print(json.dumps(rows, indent=2))
        return
    print(
        f"baseline (plain Python loop): {baseline:,.0f} steps/s; "
        f"trajectory difference to the kernel: {difference:.2e} rad"
    )
    print(f"{'batch':>6} {'steps/s':>14} {'ratio':>8} {'peak RSS (MB)':>14}")
    for row in rows:
        print(
            f"{row['batch']:>6} {row['steps_per_s']:>14,.0f} {row['ratio']:>8.0f} "
            f"{row['peak_rss_mb']:>14.0f}"
        )


if __name__ == "__main__":
    main()
