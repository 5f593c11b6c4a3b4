"""Robot-steps per second of the closed-loop arm (all six UR5 joints), against a Python loop.

    python -m benchmarks.arm_throughput [--json] [--controller pid] [--batches 64 256 1024]

Robot-steps = batch x control steps (each step: six decentralised controllers and one
forward-dynamics solve per sample). The runner calls the compiled controllers once per
step for the whole (batch, joint) array and `pin.abaInParallel` once per physics step;
the baseline, measured in the same run, is a plain Python loop over samples calling
the same compiled controller step per joint, `pin.aba` and `pin.computeMinverse` per
sample and the runner's coupled step (`sim.arm.coupled_step`) on each. Also reported:
the share of the runner's time spent in the controllers and in the dynamics, and the
previous core's figures (commit --previous, from a temporary git worktree, same run).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from benchmarks._previous import PREVIOUS_REF, previous_tree, run_script
from gaintune.sim.arm import arm_plant_of, run_arm
from gaintune.sim.arm_friction import coupled_step
from gaintune.sim.blocks import lane_blocks, metric_setup, uniform_inputs
from gaintune.sim.controllers import get_controller
from gaintune.sim.controllers._base import Nominal, Sensed
from gaintune.sim.physics import STILL_DRIVE
from gaintune.sim.robot import load_model
from gaintune.sim.runner import arm_gains
from gaintune.sim.runtime import configure_process
from gaintune.sim.scenario import Scenario, load_scenario

ROOT = Path(__file__).resolve().parents[1]


SCENARIO = ROOT / "studies" / "scenarios" / "paper_arm_square.yaml"


def scenario(seconds: float) -> Scenario:
    return load_scenario(SCENARIO).replace(duration_s=seconds, actuator="ideal")


def tuned_gains(sc: Scenario, controller: str, batch: int) -> np.ndarray:
    """(B, J, n_gains): the default gains on every joint."""
    spec = get_controller(controller)
    plant = arm_plant_of(sc)
    gains = arm_gains(sc, spec, spec.gain_matrix(None), plant.joints)
    return np.repeat(gains, batch, axis=0)


def measure(controller: str, batch: int, seconds: float) -> dict[str, float]:
    sc = scenario(seconds)
    plant = arm_plant_of(sc)
    spec = get_controller(controller)
    gains = tuned_gains(sc, controller, batch)
    run_arm(plant, spec, gains, sc.replace(duration_s=0.01))  # warm up
    timings: dict[str, float] = {}
    start = time.perf_counter()
    run_arm(plant, spec, gains, sc, timings=timings)
    took = time.perf_counter() - start
    return {
        "batch": batch,
        "steps_per_s": batch * sc.n_steps / took,
        "control_share": timings["control_s"] / took,
        "dynamics_share": timings["dynamics_s"] / took,
    }


def baseline(controller: str, batch: int = 4, seconds: float = 0.1) -> float:
    """The same closed loop, one sample and one joint at a time, with pin.aba: the
    compiled controller step called from Python on lane 0 of one chunk per joint."""
    sc = scenario(seconds)
    plant = arm_plant_of(sc)
    inputs = plant.inputs
    spec = get_controller(controller)
    full, _ = load_model(sc.robot)  # every joint moves: the full model is the plant's
    data = full.createData()
    joints = len(plant.joints)
    h = sc.step_s
    refs = [(r.position, r.velocity, r.acceleration) for r in inputs.references]
    holds, _ = metric_setup(sc, inputs)
    gains = tuned_gains(sc, controller, 1)
    no_ripple = np.zeros((1, joints))
    start = time.perf_counter()
    for _ in range(batch):
        blocks, _, _ = lane_blocks(
            spec,
            gains,
            step_s=h,
            holds=holds,
            samples=uniform_inputs(inputs, gains.shape[0]),
            recorded=np.zeros(0, dtype=np.int64),
        )
        p, s, w = blocks.params, blocks.state, blocks.buffer
        q = inputs.initial_rad.copy()
        v = np.zeros(joints)
        for j in range(joints):
            spec.init(p, s, w, j, 0, q[j])
        for k in range(sc.n_steps):
            tau = np.empty(joints)
            for j in range(joints):
                pos, vel, acc = refs[j]
                sensed = Sensed(q[j], v[j], pos[k], vel[k], acc[k])
                nominal = Nominal(
                    inputs.inertia0_kgm2[j],
                    0.0,
                    inputs.ff_coulomb_nm[j],
                    inputs.ff_viscous_nm_s[j],
                    inputs.tau_max_nm[j],
                )
                shared = spec.tick(p, j, k, k * h)
                tau[j] = spec.step(p, s, w, j, 0, shared, False, k * h, h, sensed, nominal)
            midpoint = q + 0.5 * h * v
            accel = pin.aba(full, data, midpoint, v, tau)
            upper = np.triu(pin.computeMinverse(full, data, midpoint))  # the upper triangle
            delassus = upper + np.triu(upper, 1).T
            stepped = coupled_step(
                q[None],
                v[None],
                accel[None],
                delassus=delassus[None],
                ripple_nm=no_ripple,
                drive=STILL_DRIVE,
                h_s=h,
                inputs=inputs,
            )
            q, v = stepped[0][0], stepped[1][0]
    return batch * sc.n_steps / (time.perf_counter() - start)


def previous_rows(ref: str, controller: str, batches: list[int], seconds: float) -> list[Any]:
    with previous_tree(ref) as tree:
        if tree is None:
            return []
        args = ["--json", "--controller", controller, "--seconds", str(seconds), "--batches"]
        out = run_script(tree, "benchmarks/arm_throughput.py", *args, *map(str, batches))
        rows: list[Any] = json.loads(out)
        return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--controller", default="pid")
    parser.add_argument("--batches", type=int, nargs="+", default=[64, 256, 1024])
    parser.add_argument("--seconds", type=float, default=0.5, help="simulated seconds per run")
    parser.add_argument("--previous", default=PREVIOUS_REF, help="commit of the old core")
    parser.add_argument("--no-previous", action="store_true", help="skip the old core")
    args = parser.parse_args()
    configure_process()
    previous = (
        []
        if args.no_previous
        else previous_rows(args.previous, args.controller, args.batches, args.seconds)
    )
    baseline(args.controller, batch=1, seconds=0.01)  # compile the Python entry of `step`
    base = baseline(args.controller)
    rows = []
    for batch in args.batches:
        row = measure(args.controller, batch, args.seconds)
        row["baseline_steps_per_s"] = base
        row["ratio"] = row["steps_per_s"] / base
        same_batch = [r for r in previous if r["batch"] == batch]
        if same_batch:
            row["previous_steps_per_s"] = same_batch[0]["steps_per_s"]
            row["speedup_over_previous"] = row["steps_per_s"] / same_batch[0]["steps_per_s"]
        rows.append(row)
    if args.json:
        print(json.dumps(rows, indent=2))
        return
    print(
        f"{args.controller}, 6 joints; baseline (Python loop, pin.aba per sample): "
        f"{base:,.0f} robot-steps/s"
    )
    print(
        f"{'batch':>6} {'robot-steps/s':>14} {'ratio':>7} {'controllers':>12} {'dynamics':>9} "
        f"{'previous':>12} {'speed-up':>9}"
    )
    for r in rows:
        old = r.get("previous_steps_per_s")
        speedup = r.get("speedup_over_previous")
        print(
            f"{r['batch']:>6} {r['steps_per_s']:>14,.0f} {r['ratio']:>7.1f} "
            f"{100 * r['control_share']:>11.0f}% {100 * r['dynamics_share']:>8.0f}% "
            f"{f'{old:,.0f}' if old else '-':>12} {f'{speedup:.2f}x' if speedup else '-':>9}"
        )


if __name__ == "__main__":
    main()
