"""Wall time of `gaintune robustness` work: every margin of one gain set on four scenarios.

    python -m benchmarks.robustness [--json] [--gains FILE] [--controller NAME]

The paper's nominal square and sine and its disturbance step and sine, each the full set
of sweeps (`tuner.robustness.scenario_robustness`: delay, actuator gain low and high,
inertia low and high, payload, noise floor, sensitivity). Warm: a first pass compiles or
loads the kernels. `serial_seconds` is the same work on one thread, measured in the same
run (the margins' sweeps run on as many threads as there are cores).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from unittest import mock

ROOT = Path(__file__).resolve().parents[1]

SCENARIOS = (
    "paper_nominal_square",
    "paper_nominal_sine",
    "paper_disturbance_step",
    "paper_disturbance_sine",
)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--gains", type=Path, help="a gains YAML (default: the defaults)")
    parser.add_argument("--controller", default="dosmc")
    args = parser.parse_args()

    from gaintune.sim.runtime import configure_process

    configure_process()
    from gaintune.sim.controllers import get_controller
    from gaintune.sim.scenario import load_scenario
    from gaintune.tuner import robustness
    from gaintune.tuner.best_gains import read_gains

    gains = get_controller(args.controller).defaults()
    if args.gains is not None:
        gains = {**gains, **read_gains(args.gains)[1]}
    scenarios = [load_scenario(ROOT / "studies" / "scenarios" / f"{n}.yaml") for n in SCENARIOS]

    def measure() -> tuple[float, list[int | None]]:
        start = time.perf_counter()
        margins = [
            robustness.scenario_robustness(sc, args.controller, gains).delay_margin_steps
            for sc in scenarios
        ]
        return time.perf_counter() - start, margins

    measure()  # compile or load the kernels
    seconds, margins = measure()
    with mock.patch.object(robustness, "kernel_threads", return_value=1):
        serial_seconds, serial_margins = measure()
    assert serial_margins == margins, "threads changed a result"
    row = {
        "controller": args.controller,
        "scenarios": list(SCENARIOS),
        "seconds": seconds,
        "serial_seconds": serial_seconds,
        "speedup_threads": serial_seconds / seconds,
        "delay_margin_steps": margins,
    }
    if args.json:
        print(json.dumps(row, indent=2))
        return
    print(
        f"{args.controller}, every margin on {len(scenarios)} scenarios: {seconds:.2f} s warm "
        f"({serial_seconds:.2f} s on one thread); delay margins {margins} periods"
    )


if __name__ == "__main__":
    main()
