"""The figures of docs/identification.md's whole-arm section, on the tests' simulated UR5
(`tests.arm_sim`, exact Coulomb friction):

    PYTHONPATH=. python -m tests.arm_figures [duration_s] [seed]

base parameters within 5 % (and how many the log determines to 5 %: a 95 % interval
within 5 % of the value), the intervals' coverage, each joint's friction error and its
held-out torque RMS over the simulated noise."""

from __future__ import annotations

import sys

import numpy as np

from gaintune.ident.arm import identify_arm
from gaintune.ident.arm.base import standard_parameters
from tests.arm_sim import TORQUE_NOISE_NM, simulate_arm


def main(duration_s: float = 20.0, seed: int = 7) -> None:
    run = simulate_arm(duration_s, seed)
    fit = identify_arm(run.nominal, run.log)
    truth = fit.projection.matrix @ standard_parameters(run.true)
    values = list(fit.base_ls.values())
    error = np.abs(np.array([v.value for v in values]) - truth) / np.abs(truth)
    determined = np.array([v.ci95_high - v.value < 0.05 * abs(v.value) for v in values])
    inside = np.array([v.ci95_low <= t <= v.ci95_high for v, t in zip(values, truth, strict=True)])
    print(
        f"{duration_s:g} s, seed {seed}: {np.sum(error < 0.05)}/{error.size} base parameters "
        f"within 5 % (median {100 * np.median(error):.2f} %); {determined.sum()} determined "
        f"to 5 % by their intervals, {np.sum(error[determined] < 0.05)} of them within 5 % "
        f"(at most {100 * error[determined].max():.2f} %); intervals cover "
        f"{inside.sum()}/{inside.size}"
    )
    for i in np.flatnonzero(error >= 0.05):
        print(
            f"  {fit.projection.names[i]}: {100 * error[i]:.1f} % off, "
            f"{'determined' if determined[i] else 'undetermined'}, "
            f"{'inside' if inside[i] else 'outside'} its interval"
        )
    true_friction = run.friction.reshape(-1, 3)
    for j, (joint, fitted) in enumerate(fit.friction.items()):
        coulomb, viscous = fitted["coulomb"].value, fitted["viscous"].value
        print(
            f"  {joint:20s} coulomb {100 * (coulomb / true_friction[j, 0] - 1):+.2f} %, "
            f"viscous {100 * (viscous / true_friction[j, 1] - 1):+.2f} %, offset "
            f"{fitted['offset'].value - true_friction[j, 2]:+.3f} Nm; held-out "
            f"{fit.validation[joint].rms_error_nm / TORQUE_NOISE_NM:.3f}x the noise"
        )


if __name__ == "__main__":
    arguments = sys.argv[1:]
    main(float(arguments[0]) if arguments else 20.0, int(arguments[1]) if arguments[1:] else 7)
