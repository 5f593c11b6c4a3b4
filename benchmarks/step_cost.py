"""Cost per control step of each controller's joint kernel, against a previous commit.

    python -m benchmarks.step_cost --previous REF [--json] [--controllers pid ladrc]
        [--rounds 3] [--repeats 15] [--batch 1024] [--cpu 1]

Issue 24 bounds the plant's step at 1.3x the cost per control step of the kernel before
it. Each measurement is a child process of one tree, this checkout or a temporary
worktree of REF, with that tree's `gaintune` first on the path. The child's code is
this file's, and it calls only `simulate` and `get_controller`, which every tree has.
It runs one kernel thread (`NUMBA_NUM_THREADS=1`) pinned to one core, compiles or loads
the kernel, then runs the paper's nominal square (4 s, B samples of distinct gains) REPEATS
times and reports its best CPU time per lane and control step. The trees alternate,
controller by controller, for ROUNDS rounds. A controller's ratio is the median over the
rounds of each round's now / previous. On this shared 2-core machine, one process's best
moved by 20-50 % with two kernel threads, and repeats to a few percent with one pinned
thread.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
CONTROLLERS = ("pid", "ladrc", "dosmc", "smc", "ros2_pid")
SCENARIO = Path("studies") / "scenarios" / "paper_nominal_square.yaml"  # in each tree


def child(name: str, batch: int, repeats: int) -> dict[str, Any]:
    """In the child: the best CPU nanoseconds per lane-step of `name`'s joint kernel."""
    import numpy as np

    from gaintune.sim.controllers import get_controller
    from gaintune.sim.runner import simulate
    from gaintune.sim.scenario import load_scenario

    scenario = load_scenario(Path.cwd() / SCENARIO).replace(duration_s=4.0, physics_substeps=1)
    spec = get_controller(name)
    # kernel_roofline.distinct_gains's draw, written out: this runs on the other tree's
    # package, whose benchmarks may not have it
    gains = np.tile([g.default for g in spec.gains], (batch, 1))
    tuned = [j for j, g in enumerate(spec.gains) if g.tune]
    rng = np.random.default_rng(0)
    gains[:, tuned] *= rng.uniform(0.8, 1.25, (batch, len(tuned)))  # distinct samples
    simulate(scenario, name, gains)  # compile or load the kernel, build the plant
    best = float("inf")
    for _ in range(repeats):
        started = time.process_time()
        simulate(scenario, name, gains)
        best = min(best, time.process_time() - started)
    return {"controller": name, "ns_per_step": best / (batch * scenario.n_steps) * 1e9}


def measure(tree: Path, name: str, args: argparse.Namespace) -> float:
    env = {**os.environ, "PYTHONPATH": str(tree), "NUMBA_NUM_THREADS": "1"}
    command = [sys.executable, str(Path(__file__).resolve()), "--child", name]
    command += ["--batch", str(args.batch), "--repeats", str(args.repeats), "--cpu", str(args.cpu)]
    out = subprocess.run(command, cwd=tree, env=env, check=True, capture_output=True, text=True)
    return float(json.loads(out.stdout.strip().splitlines()[-1])["ns_per_step"])


def compare(previous: Path, args: argparse.Namespace) -> list[dict[str, Any]]:
    runs: dict[tuple[str, str], list[float]] = {}
    for _ in range(args.rounds):
        for name in args.controllers:
            for label, tree in (("previous", previous), ("now", ROOT)):
                runs.setdefault((label, name), []).append(measure(tree, name, args))
    rows = []
    for name in args.controllers:
        now, before = runs[("now", name)], runs[("previous", name)]
        ratios = [a / b for a, b in zip(now, before, strict=True)]
        rows.append(
            {
                "controller": name,
                "ns_per_step": min(now),
                "previous_ns_per_step": min(before),
                "ratio": statistics.median(ratios),
                "round_ratios": ratios,
            }
        )
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--previous", required=False, help="commit of the kernel before")
    parser.add_argument("--json", action="store_true", help="print JSON")
    parser.add_argument("--controllers", nargs="+", default=list(CONTROLLERS))
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--repeats", type=int, default=15)
    parser.add_argument("--batch", type=int, default=1024)
    parser.add_argument("--cpu", type=int, default=1, help="the core the children run on")
    parser.add_argument("--child", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        os.sched_setaffinity(0, {args.cpu % (os.cpu_count() or 1)})
        print(json.dumps(child(args.child, args.batch, args.repeats)))
        return
    if not args.previous:
        parser.error("--previous: the commit to compare with is required")
    # imported here: a child runs this file as a script, outside the package
    from benchmarks._previous import previous_tree

    with previous_tree(args.previous) as tree:
        if tree is None:
            sys.exit(2)
        rows = compare(tree, args)
    if args.json:
        print(json.dumps(rows, indent=2))
        return
    print(f"CPU ns per lane and control step, B = {args.batch}, one pinned kernel thread")
    print(f"{'controller':>10} {'now':>8} {args.previous[:10]:>10} {'ratio':>6}  rounds")
    for row in rows:
        rounds = ", ".join(f"{r:.2f}" for r in row["round_ratios"])
        print(
            f"{row['controller']:>10} {row['ns_per_step']:>8.2f}"
            f" {row['previous_ns_per_step']:>10.2f} {row['ratio']:>6.2f}  {rounds}"
        )


if __name__ == "__main__":
    main()
