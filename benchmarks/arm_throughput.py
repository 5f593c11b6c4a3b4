"""Robot-steps per second of the closed-loop arm (all six UR5 joints), against a Python loop.

    python benchmarks/arm_throughput.py [--json] [--controller pid] [--batches 64 256 1024]

Robot-steps = batch x control steps (each step: six decentralised controllers and one
forward-dynamics solve per sample). The runner calls the compiled controllers once per
step for the whole (batch, joint) array and `pin.abaInParallel` once per physics step;
the baseline, measured in the same run, is a plain Python loop over samples calling
the same compiled controller step per joint and `pin.aba` per sample. Also reported:
the share of the runner's time spent in the controllers and in the dynamics.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
import pinocchio as pin

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from sim.arm import arm_plant_of, friction_step, run_arm  # noqa: E402
from sim.controllers import get_controller  # noqa: E402
from sim.robot import load_model  # noqa: E402
from sim.runner import arm_gains  # noqa: E402
from sim.scenario import Scenario, load_scenario  # noqa: E402

SCENARIO = ROOT / "studies" / "scenarios" / "paper_arm_square.yaml"


def scenario(seconds: float) -> Scenario:
    return load_scenario(SCENARIO).replace(duration_s=seconds, actuator="ideal")


def prepared(sc: Scenario, controller: str, batch: int) -> tuple[np.ndarray, np.ndarray]:
    spec = get_controller(controller)
    plant = arm_plant_of(sc)
    gains = arm_gains(sc, spec, spec.gain_matrix(None), plant.joints)
    gains = np.repeat(gains, batch, axis=0)
    joints = len(plant.joints)
    params = spec.prepare(spec.columns(gains.reshape(batch * joints, -1)), sc.step_s)
    params = np.ascontiguousarray(params.reshape(batch, joints, -1))
    state = np.zeros((batch, joints, spec.state_size(params.reshape(batch * joints, -1))))
    return params, state


def measure(controller: str, batch: int, seconds: float) -> dict[str, float]:
    sc = scenario(seconds)
    plant = arm_plant_of(sc)
    spec = get_controller(controller)
    params, state = prepared(sc, controller, batch)
    run_arm(plant, spec, params, state.copy(), sc.replace(duration_s=0.01))  # warm up
    timings: dict[str, float] = {}
    start = time.perf_counter()
    run_arm(plant, spec, params, state, sc, timings=timings)
    took = time.perf_counter() - start
    return {
        "batch": batch,
        "steps_per_s": batch * sc.n_steps / took,
        "control_share": timings["control_s"] / took,
        "dynamics_share": timings["dynamics_s"] / took,
    }


def baseline(controller: str, batch: int = 4, seconds: float = 0.1) -> float:
    """The same closed loop, one sample and one joint at a time, with pin.aba."""
    sc = scenario(seconds)
    plant = arm_plant_of(sc)
    spec = get_controller(controller)
    params, state = prepared(sc, controller, batch)
    full, _ = load_model(sc.robot)  # every joint moves: the full model is the plant's
    data = full.createData()
    joints = len(plant.joints)
    h = sc.step_s
    refs = [(r.position, r.velocity, r.acceleration) for r in plant.references]
    start = time.perf_counter()
    for b in range(batch):
        q = plant.initial_rad.copy()
        v = np.zeros(joints)
        for j in range(joints):
            spec.init(params[b, j], state[b, j], q[j])
        for k in range(sc.n_steps):
            tau = np.empty(joints)
            for j in range(joints):
                pos, vel, acc = refs[j]
                tau[j] = spec.step(
                    params[b, j],
                    state[b, j],
                    k * h,
                    h,
                    q[j],
                    v[j],
                    pos[k],
                    vel[k],
                    acc[k],
                    plant.inertia0[j],
                    0.0,
                    plant.ff_coulomb[j],
                    plant.ff_viscous[j],
                    plant.tau_max[j],
                )
            accel = pin.aba(full, data, q, v, tau)
            v = friction_step(v + h * accel, plant.inertia_home[0], h, plant.coulomb, plant.viscous)
            q = q + h * v
    return batch * sc.n_steps / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--controller", default="pid")
    parser.add_argument("--batches", type=int, nargs="+", default=[64, 256, 1024])
    parser.add_argument("--seconds", type=float, default=0.5, help="simulated seconds per run")
    args = parser.parse_args()
    baseline(args.controller, batch=1, seconds=0.01)  # compile the Python entry of `step`
    base = baseline(args.controller)
    rows = []
    for batch in args.batches:
        row = measure(args.controller, batch, args.seconds)
        row["baseline_steps_per_s"] = base
        row["ratio"] = row["steps_per_s"] / base
        rows.append(row)
    if args.json:
        print(json.dumps(rows, indent=2))
        return
    print(
        f"{args.controller}, 6 joints; baseline (Python loop, pin.aba per sample): "
        f"{base:,.0f} robot-steps/s"
    )
    print(f"{'batch':>6} {'robot-steps/s':>14} {'ratio':>7} {'controllers':>12} {'dynamics':>9}")
    for r in rows:
        print(
            f"{r['batch']:>6} {r['steps_per_s']:>14,.0f} {r['ratio']:>7.1f} "
            f"{100 * r['control_share']:>11.0f}% {100 * r['dynamics_share']:>8.0f}%"
        )


if __name__ == "__main__":
    main()
