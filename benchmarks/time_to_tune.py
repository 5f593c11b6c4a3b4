"""Wall time to PSO-tune all four controllers on the paper's nominal study.

    python -m benchmarks.time_to_tune [--json] [--study studies/paper/nominal.yaml]
        [--robust-study studies/paper_robust/nominal.yaml | --no-robust]
        [--arm-study studies/examples/ur5_joint_by_joint.yaml | --no-arm]
        [--previous REF | --no-previous]

The robust case (`robust` in the JSON) tunes the paper_robust study: the same budget
with its constraints (a delay margin of 2 periods, a bounded saturated fraction), whose
check costs extra simulations every iteration; `robustness_seconds` is the part spent
measuring the best gains' margins at the end. The arm case (`arm_joint_by_joint`) tunes
the six UR5 joints their own PID gains, joint by joint, 30 particles x 50 iterations
each, in arm mode (pinocchio's ABA), without margins.

Runs in a fresh process, so start-up (imports, robot model, gravity tables) and loading
or compiling the kernels count. `sim_share` is the share of the wall time spent inside
the batched simulations (kernels and metrics); the rest is start-up, PSO and bookkeeping.
The same study is then tuned by the previous core (commit REF, from a temporary git
worktree, `benchmarks/_previous.py`) in the same run: `previous_seconds`. Both run warm:
each is run once first to compile or load its kernels.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from benchmarks._previous import PREVIOUS_REF, previous_tree, run_script

ROOT = Path(__file__).resolve().parents[1]
STUDY = ROOT / "studies" / "paper" / "nominal.yaml"
ROBUST_STUDY = ROOT / "studies" / "paper_robust" / "nominal.yaml"
ARM_STUDY = ROOT / "studies" / "examples" / "ur5_joint_by_joint.yaml"


def measure(study: Path) -> dict[str, object]:
    start = time.perf_counter()
    from gaintune.sim.runtime import configure_process
    from gaintune.tuner.tuning import run_tuning

    configure_process()
    from gaintune.tuner.study import load_study

    st = load_study(study)
    sim_seconds = robustness_seconds = 0.0
    per_controller = {}
    for controller in st.spec.controllers:
        spec = st.tune_spec(controller)
        result = run_tuning(spec)
        sim_seconds += result.sim_seconds
        robustness_seconds += result.robustness_seconds
        per_controller[controller] = {
            "objective": result.best_objective,
            "seconds": result.wall_seconds,
            "iterations": spec.total_iterations,
            "constraints_met": None if result.constraints is None else result.constraints.satisfied,
        }
    seconds = time.perf_counter() - start
    return {
        "controllers": per_controller,
        "seconds": seconds,
        "sim_share": sim_seconds / seconds,
        "robustness_seconds": robustness_seconds,
        "budget": f"{st.spec.optimizer.particles} particles x {st.spec.optimizer.iterations} "
        f"iterations x {len(st.scenarios)} scenarios",
    }


def timed_child(study: Path) -> dict[str, Any]:
    start = time.perf_counter()
    child = subprocess.run(
        [sys.executable, "-m", "benchmarks.time_to_tune", "--child", "--study", str(study)],
        cwd=ROOT,
        check=True,
        capture_output=True,
        text=True,
    )
    row: dict[str, Any] = json.loads(child.stdout.strip().splitlines()[-1])
    row["seconds"] = time.perf_counter() - start  # with interpreter start-up
    return row


def previous_seconds(ref: str, study: Path) -> float | None:
    with previous_tree(ref) as tree:
        if tree is None:
            return None
        # the old tree's nominal study alone: without these flags it ran its own robust,
        # arm and previous-core cases too (minutes, and a previous tree of its own)
        args = ["--json", "--no-robust", "--no-arm", "--no-previous"]
        args += ["--study", str(tree / study.relative_to(ROOT))]
        run_script(tree, "benchmarks/time_to_tune.py", *args)  # warm its kernel cache
        seconds: float = json.loads(run_script(tree, "benchmarks/time_to_tune.py", *args))[
            "seconds"
        ]
        return seconds


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--study", type=Path, default=STUDY)
    parser.add_argument("--robust-study", type=Path, default=ROBUST_STUDY)
    parser.add_argument("--no-robust", action="store_true", help="skip the robust case")
    parser.add_argument("--arm-study", type=Path, default=ARM_STUDY)
    parser.add_argument("--no-arm", action="store_true", help="skip the UR5 joint-by-joint case")
    parser.add_argument("--previous", default=PREVIOUS_REF, help="commit of the old core")
    parser.add_argument("--no-previous", action="store_true", help="skip the old core")
    parser.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    study = args.study.resolve()
    if args.child:
        print(json.dumps(measure(study)))
        return
    timed_child(study)  # compile or load the kernels
    row = timed_child(study)
    if not args.no_robust:
        row["robust"] = timed_child(args.robust_study.resolve())
    if not args.no_arm:
        arm_study = args.arm_study.resolve()
        timed_child(arm_study)  # the arm kernels
        row["arm_joint_by_joint"] = timed_child(arm_study)
    if not args.no_previous:
        row["previous_seconds"] = previous_seconds(args.previous, study)
    if args.json:
        print(json.dumps(row, indent=2))
        return
    print(
        f"{row['budget']}, PSO, all four controllers: {row['seconds']:.2f} s "
        f"(simulation {100 * row['sim_share']:.0f} %; measuring the best gains' margins "
        f"{row['robustness_seconds']:.2f} s)"
        + (
            f"; previous core: {row['previous_seconds']:.2f} s"
            if row.get("previous_seconds")
            else ""
        )
    )
    for name, c in row["controllers"].items():
        print(f"  {name:6s} J = {c['objective']:.4f} in {c['seconds']:.2f} s")
    if "robust" in row:
        robust = row["robust"]
        print(
            f"robust study ({robust['budget']}, constraints): {robust['seconds']:.2f} s "
            f"(simulation {100 * robust['sim_share']:.0f} %, of which measuring the best "
            f"gains' margins {robust['robustness_seconds']:.2f} s)"
        )
        for name, c in robust["controllers"].items():
            print(
                f"  {name:6s} J = {c['objective']:.4f} in {c['seconds']:.2f} s, "
                f"constraints {'met' if c['constraints_met'] else 'missed'}"
            )
    if "arm_joint_by_joint" in row:
        arm = row["arm_joint_by_joint"]
        for name, c in arm["controllers"].items():
            print(
                f"UR5, six joints their own {name.upper()} gains, joint by joint "
                f"({arm['budget']} per joint, {c['iterations']} iterations in all): "
                f"{arm['seconds']:.2f} s (simulation {100 * arm['sim_share']:.0f} %), "
                f"J of the last joint {c['objective']:.4f}"
            )


if __name__ == "__main__":
    main()
