"""Is a change to the simulator bit-identical? Every output of `simulate` for every
controller on scenarios that each exercise a plant effect, in this checkout and in a
worktree of another commit, compared array by array.

    python -m benchmarks.kernel_neutrality --against REF [--json]

Each side runs this file in a child process with its own tree first on the path (so the
scenarios and the API used are those both trees have: `simulate`, `load_scenario`,
`Scenario.replace`), on three gain sets per controller: the defaults and two draws
around them. Compared, per controller and scenario: the recorded error and torque, the
objective, the failure time and every metric (`np.array_equal`, NaN equal to NaN). Exit
code 1 if an array differs or is missing on one side. `benchmarks.neutrality` compares
the command line's output files (the demo, the optimisers, the report); this compares
the kernels on the effects those do not reach (an encoder, a backlash, physics
sub-steps, a running start, arm mode, ...).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks._previous import previous_tree

ROOT = Path(__file__).resolve().parents[1]
SQUARE = "studies/scenarios/paper_nominal_square.yaml"
DISTURBANCE = "studies/scenarios/paper_disturbance_step.yaml"
RUNNING = {"angle_rad": 0.05, "velocity_rad_s": 0.2, "command_nm": 4.0}
# scenario name -> changes to the nominal square wave (2.5 s), or a scenario file
VARIANTS: dict[str, dict[str, Any] | str] = {
    "nominal": {},
    "disturbance": DISTURBANCE,
    "payload": {"payload": {"mass_kg": 1.5, "t_s": 1.0}},
    "delay": {"control_delay_steps": 2},
    "ideal actuator": {"actuator": "ideal"},
    "encoder": {"encoder_counts_per_rev": 4096},
    "substeps and payload": {"physics_substeps": 3, "payload": {"mass_kg": 1.0, "t_s": 0.5}},
    "backlash": {"backlash_rad": 0.002},
    "gain, inertia errors": {"actuator_gain": 0.8, "inertia_mismatch": 1.7, "inertia_scale": 1.3},
    "running start": {"initial_state": RUNNING, "control_delay_steps": 1},
    "arm": {"mode": "arm", "duration_s": 0.4},
}


def outputs(tree: Path) -> dict[str, np.ndarray]:
    """Every compared array of `tree`'s simulator, by controller/scenario/output."""
    from gaintune.sim.controllers import CONTROLLERS
    from gaintune.sim.runner import simulate
    from gaintune.sim.runtime import configure_process
    from gaintune.sim.scenario import load_scenario

    configure_process()
    square = load_scenario(tree / SQUARE).replace(duration_s=2.5)
    out: dict[str, np.ndarray] = {}
    for name, spec in CONTROLLERS.items():
        rng = np.random.default_rng(0)
        gains = np.tile([g.default for g in spec.gains], (3, 1))
        tuned = [j for j, g in enumerate(spec.gains) if g.tune]
        gains[1:, tuned] *= rng.uniform(0.7, 1.4, (2, len(tuned)))
        for variant, change in VARIANTS.items():
            if variant == "running start" and spec.warm is None:
                continue  # DOSMC starts at rest only
            sc = (
                load_scenario(tree / change)
                if isinstance(change, str)
                else square.replace(**change)
            )
            run = simulate(sc, name, gains, record=True)
            key = f"{name}/{variant}"
            assert run.error_rad is not None and run.torque_nm is not None  # recorded
            out[f"{key}/error"], out[f"{key}/torque"] = run.error_rad, run.torque_nm
            out[f"{key}/objective"], out[f"{key}/fail_time"] = run.objective, run.fail_time_s
            out.update({f"{key}/{m}": v for m, v in run.metrics.items()})
    return out


def side(tree: Path, dump: Path) -> None:
    """This file run in a child with `tree`'s packages first: its outputs into `dump`."""
    env = {**os.environ, "PYTHONPATH": str(tree)}
    subprocess.run(
        [sys.executable, str(Path(__file__).resolve()), "--dump", str(dump), "--tree", str(tree)],
        cwd=tree,
        env=env,
        check=True,
    )


def differing(ours: Path, theirs: Path) -> tuple[int, list[str]]:
    a, b = np.load(ours), np.load(theirs)
    names = sorted(set(a.files) | set(b.files))
    bad = [
        n
        for n in names
        if n not in a.files or n not in b.files or not np.array_equal(a[n], b[n], equal_nan=True)
    ]
    return len(names), bad


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--against", help="the commit to compare with")
    parser.add_argument("--json", action="store_true", help="print one JSON document")
    parser.add_argument("--dump", type=Path, help=argparse.SUPPRESS)  # child process
    parser.add_argument("--tree", type=Path, default=ROOT, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.dump is not None:
        np.savez(args.dump, **outputs(args.tree))  # type: ignore[arg-type]  # numpy's stub
        return
    if not args.against:
        parser.error("--against REF is required")
    with tempfile.TemporaryDirectory(prefix="gaintune-kernel-neutrality-") as scratch:
        with previous_tree(args.against) as tree:
            if tree is None:
                raise SystemExit(f"no worktree of {args.against}")
            side(tree, Path(scratch) / "theirs.npz")
        side(ROOT, Path(scratch) / "ours.npz")
        count, bad = differing(Path(scratch) / "ours.npz", Path(scratch) / "theirs.npz")
    if args.json:
        print(json.dumps({"against": args.against, "arrays": count, "differ": bad}, indent=2))
    else:
        print(f"{count} arrays compared with {args.against}: {len(bad)} differ")
        for name in bad:
            print(f"  {name}")
    sys.exit(1 if bad else 0)


if __name__ == "__main__":
    main()
