"""Logs made by the simulator: a robot whose plant the test (or the worked example)
knows and `identify` does not.

The plan's reference drives the true scenario with the robot's controller, and the
recorded angle gets the measurement noise of the paper's SNR (124 dB of the reference's
power, `sim.signals.noise_sigma`) from its own seeded stream.

    python -m gaintune.ident.synthetic TRUTH.yaml PLAN.csv OUT.csv [--controller pid]
        [--set kp=300 ...] [--snr-db 124] [--seed 0]
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np
from scipy.signal import lfilter

from gaintune.ident import ROBOT_CONTROLLER
from gaintune.ident.excitation import plan_scenario
from gaintune.ident.log import RobotLog, TorqueLog
from gaintune.sim.controllers import parse_assignments
from gaintune.sim.robot import home_angle
from gaintune.sim.runner import SimResult, simulate
from gaintune.sim.scenario import Scenario, load_scenario
from gaintune.sim.signals import noise_sigma

PAPER_POSITION_SNR_DB = 124.0


def _true_run(
    truth: Scenario, reference_rad: np.ndarray, controller: str, gains: dict[str, float]
) -> tuple[np.ndarray, SimResult]:
    """(the reference relative to home, the true plant's noiseless run along it)."""
    relative = reference_rad - home_angle(truth.robot, truth.home, truth.joint)
    scenario = plan_scenario(truth.replace(duration_s=relative.size * truth.step_s), relative)
    run = simulate(scenario.replace(noise=None), controller, gains, record=True)
    if not run.success[0] or run.torque_nm is None:
        raise ValueError(f"the true plant diverged: {run.message}")
    return relative, run


def _measured(
    relative: np.ndarray, run: SimResult, snr_db: float | None, seed: int, noise_lag1: float = 0.0
) -> np.ndarray:
    """The run's angle as an encoder-less sensor reads it: with the SNR's noise, white,
    or coloured as a filtered sensor's: AR(1) with lag-1 correlation `noise_lag1` and the
    same standard deviation, stationary from the first sample."""
    q = run.position_rad[0][: relative.size]
    rng = np.random.default_rng(seed)
    sigma = noise_sigma(relative, snr_db)
    if noise_lag1 == 0.0:
        return q + rng.normal(0.0, sigma, q.size)
    shocks = rng.normal(0.0, sigma, q.size + 1)
    gain = math.sqrt(1.0 - noise_lag1**2)
    noise, _ = lfilter([gain], [1.0, -noise_lag1], shocks[1:], zi=[noise_lag1 * shocks[0]])
    return q + noise


def synthetic_log(
    truth: Scenario,
    reference_rad: np.ndarray,
    controller: str,
    gains: dict[str, float],
    *,
    snr_db: float | None = PAPER_POSITION_SNR_DB,
    seed: int = 0,
    noise_lag1: float = 0.0,
) -> RobotLog:
    """The log the true plant would record following `reference_rad` (absolute, one
    sample per control period from t = 0), its noise white or (`noise_lag1` > 0)
    coloured."""
    relative, run = _true_run(truth, reference_rad, controller, gains)
    q = _measured(relative, run, snr_db, seed, noise_lag1)
    return RobotLog("synthetic", np.arange(relative.size) * truth.step_s, q, reference_rad)


def synthetic_torque_log(
    truth: Scenario,
    reference_rad: np.ndarray,
    controller: str,
    gains: dict[str, float],
    *,
    snr_db: float | None = PAPER_POSITION_SNR_DB,
    seed: int = 0,
) -> TorqueLog:
    """The log of the torque applied at the joint and the angle, the true plant driven
    by its controller along `reference_rad`. The applied torque is the command delayed
    and scaled by the actuator gain, so the true scenario's actuator must be `ideal`
    (the two-mass actuator's link torque is not recorded)."""
    if truth.actuator != "ideal":
        raise ValueError("a torque log needs the ideal actuator (the link torque is not recorded)")
    relative, run = _true_run(truth, reference_rad, controller, gains)
    assert run.torque_nm is not None
    command = run.torque_nm[0][: relative.size]
    d = truth.control_delay_steps
    applied = truth.actuator_gain * np.concatenate([np.zeros(d), command[: command.size - d]])
    q = _measured(relative, run, snr_db, seed)
    return TorqueLog("synthetic", np.arange(relative.size) * truth.step_s, q, applied)


def write_log(log: RobotLog, path: str | Path) -> None:
    table = np.column_stack([log.time_s, log.position_rad, log.reference_rad])
    np.savetxt(path, table, delimiter=",", header="t,q,r", comments="", fmt="%.10g")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("truth", type=Path)
    parser.add_argument("plan", type=Path)
    parser.add_argument("out", type=Path)
    parser.add_argument("--controller", default=ROBOT_CONTROLLER)
    parser.add_argument("--set", dest="assignments", action="append", default=[])
    parser.add_argument("--snr-db", type=float, default=PAPER_POSITION_SNR_DB)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    truth = load_scenario(args.truth)
    plan = np.loadtxt(args.plan, delimiter=",", skiprows=1)
    gains = parse_assignments(args.assignments)
    log = synthetic_log(
        truth, plan[:, 1], args.controller, gains, snr_db=args.snr_db, seed=args.seed
    )
    write_log(log, args.out)


if __name__ == "__main__":
    main()
