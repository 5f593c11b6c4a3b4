"""What a tuning job costs, in physics steps: what the workers will actually compute.

    tuning     = (particles x iterations + 1) x sum over training scenarios of
                 (1 + margin-constraint check points) x steps
                 (the + 1: the best gains scored once more for their figures)
    validation = sum over validation scenarios of steps   (the best gains, once)
    robustness = sum over the base scenarios of ROBUSTNESS_RUNS(controller) x steps
    steps      = duration_s x control_rate_hz x physics_substeps   (of one scenario)

`iterations` is the whole run's (per joint in a joint-by-joint run). Robustness is an
upper bound: every margin sweep walks its whole grid and bisects (`tuner.robustness`).
The service refuses a job above GAINTUNE_MAX_JOB_STEPS (`api.specs`); `gaintune tune
--dry-run` prints the same figure. Python ints throughout: no product can wrap.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from gaintune.sim.controllers import CONTROLLERS
from gaintune.sim.scenario import Scenario
from gaintune.tuner.constraints import margin_points
from gaintune.tuner.robustness import Ranges, geometric_grid
from gaintune.tuner.sensitivity import SENSITIVITY_FACTORS
from gaintune.tuner.spec import TuneSpec

BISECTIONS = 3  # `sweep_margin`'s refine steps
SNR_TOP_DB = 200.0  # above any scenario's noise: the noise floor's longest grid
FORMULA = (
    "(particles x iterations + 1) x scenario steps (x margin check points) + validation steps "
    "+ robustness runs x base scenario steps; steps = duration_s x control_rate_hz x "
    "physics_substeps"
)


def scenario_steps(scenario: Scenario) -> int:
    """Physics steps of one run of one candidate on `scenario`."""
    return scenario.n_steps * scenario.physics_substeps


RANGES = Ranges()  # the sweeps' extents the service measures margins with


def robustness_runs(controller: str, ranges: Ranges = RANGES) -> int:
    """An upper bound on the runs of one gain set's margins on one scenario: the nominal
    run, every delay, both sides of the gain and inertia sweeps, payload, noise floor,
    and the sensitivity batch (each gain at each factor)."""
    sweep = len(geometric_grid(1.0, ranges.gain_factor_max, True)) + BISECTIONS
    inertia = len(geometric_grid(1.0, ranges.inertia_factor_max, True)) + BISECTIONS
    payload = math.ceil(ranges.payload_max_kg / ranges.payload_step_kg) + BISECTIONS
    noise = math.ceil((SNR_TOP_DB - ranges.snr_floor_db) / ranges.snr_step_db) + BISECTIONS
    gains = len(CONTROLLERS[controller].gains)
    return (
        1
        + ranges.max_extra_delay_steps
        + 2 * sweep
        + 2 * inertia
        + payload
        + noise
        + len(SENSITIVITY_FACTORS) * gains
    )


@dataclass(frozen=True)
class JobCost:
    """A job's physics steps, by where they go."""

    tuning: int
    validation: int
    robustness: int

    @property
    def total(self) -> int:
        return self.tuning + self.validation + self.robustness

    def describe(self) -> str:
        return (
            f"{self.total:.3e} physics steps (tuning {self.tuning:.3e}, validation "
            f"{self.validation:.3e}, robustness {self.robustness:.3e})"
        )


def job_cost(spec: TuneSpec) -> JobCost:
    """The physics steps `spec` will cost (see the module's formula)."""
    per_candidate = 0
    for scenario in spec.scenarios:
        checks = sum(len(margin_points(c, scenario)) for c in spec.constraints if c.is_margin)
        per_candidate += (1 + checks) * scenario_steps(scenario)
    # every candidate of every iteration, then the best gains once more (`tuner.tuning`)
    tuning = (spec.particles * spec.total_iterations + 1) * per_candidate
    validation = sum(scenario_steps(sc) for sc in spec.validation)
    robustness = 0
    if spec.robustness:
        runs = robustness_runs(spec.controller)
        bases = spec.robustness_scenarios or spec.scenarios
        robustness = runs * sum(scenario_steps(sc) for sc in bases)
    return JobCost(tuning, validation, robustness)
