"""Wall time to PSO-tune all four controllers on the paper's nominal study.

    python benchmarks/time_to_tune.py [--json] [--study studies/paper/nominal.yaml]

Runs in a fresh process, so start-up (imports, robot model, gravity tables) and loading
or compiling the kernels count. `sim_share` is the share of the wall time spent inside
the batched simulations (kernels and metrics); the rest is start-up, PSO and bookkeeping.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
STUDY = ROOT / "studies" / "paper" / "nominal.yaml"


def measure(study: Path) -> dict[str, object]:
    start = time.perf_counter()
    sys.path.insert(0, str(ROOT))
    from tuner.loop import run_tuning
    from tuner.study import load_study

    st = load_study(study)
    sim_seconds = 0.0
    per_controller = {}
    for controller in st.spec.controllers:
        result = run_tuning(st.tune_spec(controller))
        sim_seconds += result.sim_seconds
        per_controller[controller] = {
            "objective": result.best_objective,
            "seconds": result.wall_seconds,
        }
    seconds = time.perf_counter() - start
    return {
        "controllers": per_controller,
        "seconds": seconds,
        "sim_share": sim_seconds / seconds,
        "budget": f"{st.spec.optimizer.particles} particles x {st.spec.optimizer.iterations} "
        f"iterations x {len(st.scenarios)} scenarios",
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--study", type=Path, default=STUDY)
    parser.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        print(json.dumps(measure(args.study)))
        return
    start = time.perf_counter()
    child = subprocess.run(
        [sys.executable, __file__, "--child", "--study", str(args.study)],
        check=True,
        capture_output=True,
        text=True,
    )
    row = json.loads(child.stdout.strip().splitlines()[-1])
    row["seconds"] = time.perf_counter() - start  # with interpreter start-up
    if args.json:
        print(json.dumps(row, indent=2))
        return
    print(
        f"{row['budget']}, PSO, all four controllers: {row['seconds']:.2f} s "
        f"(simulation {100 * row['sim_share']:.0f} %)"
    )
    for name, c in row["controllers"].items():
        print(f"  {name:6s} J = {c['objective']:.4f} in {c['seconds']:.2f} s")


if __name__ == "__main__":
    main()
