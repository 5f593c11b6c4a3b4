"""The bias of identification from a torque log, by position noise level.

    python -m benchmarks.torque_bias [--json] [--seeds 5] [--snr-db 60 70 80]

The shipped example's elbow (studies/examples/identify: the two-link arm's URDF) with
known friction, inertia scale and payload is driven by its PID along a multisine plan;
`synthetic_torque_log` records the applied torque and the angle with measurement noise
at each SNR, and `identify_torque` fits the four parameters. Each row gives, per
parameter, the mean relative error over the seeds (the bias) and the spread, and how
many logs were refused. The same logs are fitted without the both-sides filter
(`regression.both_sides_filter` replaced by the identity) in the same run, as the
baseline: the acceleration's noise in the regressor biases the inertia scale low.
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Callable
from typing import Any
from unittest import mock

import numpy as np

from gaintune.ident import regression
from gaintune.ident.excitation import make_plan
from gaintune.ident.fit import FitError
from gaintune.ident.synthetic import synthetic_torque_log
from gaintune.sim.scenario import load_scenario
from gaintune.tuner.study import SHIPPED_STUDIES

TRUE = {"coulomb": 0.9, "viscous": 0.35, "inertia_scale": 1.3, "payload_mass": 0.6}
ROBOT_GAINS = {"kp": 300.0, "ki": 100.0, "kd": 20.0}


def no_filter(step_s: float) -> Callable[[np.ndarray], np.ndarray]:
    return lambda signal: signal


def bias_row(snr_db: float, seeds: int, filtered: bool) -> dict[str, Any]:
    base = load_scenario(SHIPPED_STUDIES / "examples" / "identify" / "scenarios" / "elbow.yaml")
    base = base.replace(actuator="ideal", control_delay_steps=0)
    truth = base.replace(
        friction={"coulomb_nm": TRUE["coulomb"], "viscous_nm_s": TRUE["viscous"]}
        | {"feedforward_fraction": 0.0},
        inertia_scale=TRUE["inertia_scale"],
        payload={"mass_kg": TRUE["payload_mass"], "t_s": 0.0, "frame": "tool0"},
    )
    plan = make_plan(
        base,
        "multisine",
        amplitude_rad=0.2,
        band_hz=(0.5, 3.0),
        duration_s=6.0,
        controller="pid",
        gains=ROBOT_GAINS,
    )
    errors: dict[str, list[float]] = {name: [] for name in TRUE}
    refused = 0
    for seed in range(seeds):
        log = synthetic_torque_log(
            truth, plan.reference_rad, "pid", ROBOT_GAINS, snr_db=snr_db, seed=seed
        )
        with mock.patch.object(
            regression, "both_sides_filter", regression.both_sides_filter if filtered else no_filter
        ):
            try:
                fit = regression.identify_torque(base, log, list(TRUE))
            except FitError:
                refused += 1
                continue
        for name, true in TRUE.items():
            errors[name].append(fit.fitted[name].value / true - 1.0)
    return {
        "snr_db": snr_db,
        "both_sides_filter": filtered,
        "refused": refused,
        "bias": {n: float(np.mean(e)) if e else None for n, e in errors.items()},
        "spread": {n: float(np.std(e)) if e else None for n, e in errors.items()},
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="print one JSON document")
    parser.add_argument("--seeds", type=int, default=5, help="logs per noise level")
    parser.add_argument("--snr-db", type=float, nargs="+", default=[60.0, 70.0, 80.0])
    args = parser.parse_args()
    rows = [
        bias_row(snr, args.seeds, filtered) for snr in args.snr_db for filtered in (True, False)
    ]
    if args.json:
        print(json.dumps(rows, indent=2))
        return
    for row in rows:
        cells = ", ".join(
            f"{name} {100 * value:+.1f} %" if value is not None else f"{name} -"
            for name, value in row["bias"].items()
        )
        label = "filtered both sides" if row["both_sides_filter"] else "unfiltered"
        print(f"{row['snr_db']:g} dB, {label}: {cells}; refused {row['refused']}/{args.seeds}")


if __name__ == "__main__":
    main()
