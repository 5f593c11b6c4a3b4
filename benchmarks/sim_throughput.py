"""Control-steps per second of the DOSMC joint loop, against a plain Python loop and
against the previous (batch-outer) kernel, and the memory of a tuning-sized run.

    python -m benchmarks.sim_throughput [--json] [--batches 1 64 1024 4096]
        [--previous REF | --no-previous] [--durations 4 16]

Each measurement runs in a fresh process (so `peak_rss_mb` is that run's own peak), on
the paper's nominal square wave with one physics sub-step and no trajectory recorded, as
in tuning. The baseline is the same loop in plain Python (`benchmarks/_python_loop.py`),
measured in the same run; the benchmark checks that both compute the same trajectory.
The previous kernel is the one of commit REF, run from a temporary git worktree in the
same run (`benchmarks/_previous.py`). The memory rows run B = 4096 on scenarios of each
of `--durations` seconds: the metrics are computed in the loop, so the peak should not
grow with the scenario's length.
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks._previous import PREVIOUS_REF, previous_tree, run_script
from gaintune.sim.controllers import get_controller
from gaintune.sim.plant import joint_plant_of
from gaintune.sim.runner import simulate
from gaintune.sim.runtime import configure_process
from gaintune.sim.scenario import Scenario, load_scenario

ROOT = Path(__file__).resolve().parents[1]


SCENARIO = ROOT / "studies" / "scenarios" / "paper_nominal_square.yaml"
MEMORY_BATCH = 4096
MAX_DIFFERENCE_RAD = 1e-6  # the two computations must agree to this


def scenario(seconds: float = 4.0) -> Scenario:
    return load_scenario(SCENARIO).replace(duration_s=seconds, physics_substeps=1)


def default_gains(batch: int) -> np.ndarray:
    spec = get_controller("dosmc")
    rng = np.random.default_rng(0)
    gains = np.tile([g.default for g in spec.gains], (batch, 1))
    tuned = [j for j, g in enumerate(spec.gains) if g.tune]
    gains[:, tuned] *= rng.uniform(0.8, 1.25, (batch, len(tuned)))  # distinct samples
    return gains


def measure_batch(batch: int, seconds: float, min_seconds: float = 1.0) -> dict[str, float]:
    """Steps per second of `simulate` (kernel and metrics) at one batch size; warm first."""
    sc = scenario(seconds)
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
    return {
        "batch": batch,
        "duration_s": seconds,
        "steps_per_s": batch * sc.n_steps / best,
        "peak_rss_mb": peak_mb,
    }


def measure_baseline(seconds_of_sim: float = 4.0) -> tuple[float, float]:
    """Steps per second of the plain Python loop, and its max difference to the kernel
    over the benchmark's 4 s (the drive's creep comes after the first second)."""
    from benchmarks._python_loop import run_dosmc

    sc = scenario(seconds_of_sim)
    spec = get_controller("dosmc")
    gains = default_gains(1)
    columns = spec.columns(gains)
    params = {**columns, **spec.prepare(columns, sc.step_s)}  # the gains and what they give
    plant = joint_plant_of(sc)  # built before the clock starts, as the kernel's is
    start = time.perf_counter()
    positions = run_dosmc(plant, params, sc.step_s)
    took = time.perf_counter() - start
    compiled = simulate(sc, "dosmc", gains, record=True).position_rad[0]
    difference = float(np.max(np.abs(np.asarray(positions) - compiled)))
    return sc.n_steps / took, difference


def child(*args: str) -> dict[str, Any]:
    out = subprocess.run(
        [sys.executable, "-m", "benchmarks.sim_throughput", *args],
        cwd=ROOT,
        check=True,
        capture_output=True,
        text=True,
    ).stdout
    row: dict[str, Any] = json.loads(out.strip().splitlines()[-1])
    return row


def previous_rows(ref: str, batches: list[int]) -> dict[int, dict[str, float]]:
    """batch -> the previous kernel's row (its own `--one` child, 4 s scenario)."""
    rows: dict[int, dict[str, float]] = {}
    with previous_tree(ref) as tree:
        if tree is None:
            return rows
        for batch in batches:
            out = run_script(tree, "benchmarks/sim_throughput.py", "--one", str(batch))
            rows[batch] = json.loads(out.strip().splitlines()[-1])
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--json", action="store_true", help="print JSON")
    parser.add_argument("--batches", type=int, nargs="+", default=[1, 64, 1024, 4096])
    parser.add_argument("--durations", type=float, nargs="+", default=[4.0, 16.0])
    parser.add_argument("--previous", default=PREVIOUS_REF, help="commit of the old kernel")
    parser.add_argument("--no-previous", action="store_true", help="skip the old kernel")
    parser.add_argument("--one", type=int, help=argparse.SUPPRESS)  # child process
    parser.add_argument("--seconds", type=float, default=4.0, help=argparse.SUPPRESS)
    args = parser.parse_args()
    configure_process()
    if args.one is not None:
        print(json.dumps(measure_batch(args.one, args.seconds)))
        return
    baseline, difference = measure_baseline()
    if difference > MAX_DIFFERENCE_RAD:
        sys.exit(f"the kernel and the Python loop differ by {difference:.3g} rad (> 1e-6)")
    previous = {} if args.no_previous else previous_rows(args.previous, args.batches)
    rows = []
    for batch in args.batches:
        row = child("--one", str(batch))
        row["baseline_steps_per_s"] = baseline
        row["ratio"] = row["steps_per_s"] / baseline
        row["baseline_max_difference_rad"] = difference
        if batch in previous:
            row["previous_steps_per_s"] = previous[batch]["steps_per_s"]
            row["previous_peak_rss_mb"] = previous[batch]["peak_rss_mb"]
            row["speedup_over_previous"] = row["steps_per_s"] / previous[batch]["steps_per_s"]
        rows.append(row)
    memory = [
        child("--one", str(MEMORY_BATCH), "--seconds", str(seconds)) for seconds in args.durations
    ]
    for row in memory:  # rows of their own, after the throughput rows of today's keys
        row["kind"] = "memory"
        row["peak_rss_vs_shortest"] = row["peak_rss_mb"] / memory[0]["peak_rss_mb"]
    if args.json:
        print(json.dumps(rows + memory, indent=2))
        return
    print(
        f"baseline (plain Python loop): {baseline:,.0f} steps/s; "
        f"trajectory difference to the kernel: {difference:.2e} rad"
    )
    print(
        f"{'batch':>6} {'steps/s':>14} {'ratio':>8} {'previous':>14} {'speed-up':>9} "
        f"{'peak RSS (MB)':>14}"
    )
    for row in rows:
        old = row.get("previous_steps_per_s")
        speedup = row.get("speedup_over_previous")
        print(
            f"{row['batch']:>6} {row['steps_per_s']:>14,.0f} {row['ratio']:>8.0f} "
            f"{f'{old:,.0f}' if old else '-':>14} {f'{speedup:.1f}x' if speedup else '-':>9} "
            f"{row['peak_rss_mb']:>14.0f}"
        )
    for row in memory:
        print(
            f"B = {MEMORY_BATCH}, {row['duration_s']:g} s scenario, no trajectory: "
            f"peak RSS {row['peak_rss_mb']:.0f} MB ({row['peak_rss_vs_shortest']:.2f} x the "
            f"{args.durations[0]:g} s one)"
        )


if __name__ == "__main__":
    main()
