"""Identification: the plant parameters under which the simulated closed loop replays a
robot's log.

The log's reference drives the same kernels a tuning job runs (`sim.simulate_plants`),
with the controller and gains that ran on the robot, and the simulated angle is compared
with the recorded one: an output-error fit (Ljung, "System Identification", ch. 7). The
continuous parameters live in a unit box (log-scaled where they are scales), fitted by
`scipy.optimize.least_squares` from several seeded starts, or by CMA-ES (`cmaes`) where
the cost is not smooth; the whole-step delay is enumerated, each delay fitted in turn.
Every start's and delay's search runs side by side (`ident.side_by_side`): the
candidates they ask for at one time (a residual, a Jacobian's perturbed points, a
generation) are one batched simulation, each sample on its own plant, and each search
follows the path it follows alone.

The fit sees the log's first three quarters; the last quarter is held out, and the
fitted plant is accepted by the checks of `ident.gate`: its R^2 (of the tracking error
q - r, the part of the response the plant shapes), the whiteness of its residual, and
its prediction of the held-out quarter. A fit that fails one is refused (`GateError`)
unless forced.

The 95 % intervals are Newey-West's sandwich on the Jacobian at the optimum
(`ident.uncertainty`): they hold for a coloured residual, where s^2 (J^T J)^-1, which
assumes a white one, is too narrow.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import partial
from typing import Any

import numpy as np

from gaintune.ident.gate import (
    VALIDATION_FRACTION,
    Assessment,
    FitError,
    assess,
    calibration_record,
    failed,
    head,
    refusal,
)
from gaintune.ident.initial_state import (
    RUNNING_HINT,
    Start,
    initial_state_parameters,
    running_start,
)
from gaintune.ident.log import RobotLog
from gaintune.ident.parameters import Bounded, Parameter, parameters
from gaintune.ident.searches import (
    CMAES,
    Candidate,
    Differenced,
    Method,
    Search,
    cheapest,
    cmaes_from,
    least_squares_from,
)
from gaintune.ident.side_by_side import Ask, side_by_side
from gaintune.ident.uncertainty import Z95, hac_covariance
from gaintune.sim.calibration import Calibration, FittedValue
from gaintune.sim.controllers import get_controller
from gaintune.sim.robot import home_angle
from gaintune.sim.runner import check_initial_state, simulate_plants
from gaintune.sim.scenario import Friction, Scenario, TableReference


@dataclass(frozen=True, kw_only=True)
class FitResult:
    scenario: Scenario  # the base with the fitted values
    fitted: dict[str, FittedValue]
    rms_residual_rad: float
    r_squared: float
    simulated_rad: np.ndarray
    log: RobotLog
    evaluations: int
    assessment: Assessment  # the acceptance gate's figures and checks (`ident.gate`)


class Replay:
    """The base scenario driven by the log's reference, simulated under candidate values."""

    def __init__(
        self,
        base: Scenario,
        log: RobotLog,
        controller: tuple[str, dict[str, float]],
        start: Start = "rest",
    ):
        if base.mode != "joint":
            raise FitError("mode: identification fits one joint (mode: joint)")
        home = home_angle(base.robot, base.home, base.joint)
        relative = [float(x) for x in log.reference_rad - home]
        # the log's own noise is in q: the replay is noiseless, with no artificial d1
        self.scenario = base.replace(
            reference=TableReference(position_rad=relative).model_dump(),
            duration_s=log.samples * base.step_s,
            noise=None,
            external_disturbance=None,
        )
        if start == "running":  # `ident.initial_state`
            self.scenario = running_start(self.scenario, log, home)
        self.log, (self.controller, self.gains) = log, controller
        check_initial_state(self.scenario, get_controller(self.controller))
        self.evaluations = 0

    def simulate(self, scenario: Scenario) -> np.ndarray:
        return self.simulate_many([scenario])[0]

    def simulate_many(self, scenarios: Sequence[Scenario]) -> list[np.ndarray]:
        """The angle each scenario gives along the log (NaN where it diverged), all in
        one batched simulation: the scenarios may differ only in their plants."""
        self.evaluations += len(scenarios)
        run = simulate_plants(scenarios, self.controller, self.gains, record=True)
        samples = self.log.samples
        position = run.position_rad  # (B, N), computed once
        return [
            position[i, :samples] if run.success[i] else np.full(samples, np.nan)
            for i in range(len(scenarios))
        ]

    def candidate(self, params: list[Parameter], u: np.ndarray, delay: int | None) -> Scenario:
        sc = self.scenario
        for p, x in zip(params, u, strict=True):
            sc = p.apply(sc, p.value(float(np.clip(x, 0.0, 1.0))))
        if delay is not None:
            sc = sc.model_copy(update={"control_delay_steps": delay})
        return sc

    def residuals(
        self, params: list[Parameter], candidates: Sequence[Candidate]
    ) -> list[np.ndarray]:
        """Each candidate's residual against the log, all in one batched simulation
        (every fitted parameter, a running start's too, is a sample's own plant's:
        `sim.plant_rows`)."""
        scenarios = [self.candidate(params, u, delay) for u, delay in candidates]
        # a diverged candidate: a large finite residual keeps least_squares going
        return [
            np.nan_to_num(q - self.log.position_rad, nan=10.0)
            for q in self.simulate_many(scenarios)
        ]


def _starts(params: list[Parameter], scenario: Scenario, starts: int, seed: int) -> np.ndarray:
    """The base scenario's values first (the model before calibration), then random ones."""
    first = np.clip([p.unit_of(p.read(scenario)) for p in params], 0.0, 1.0)
    fixed = np.array([not p.random_start for p in params], dtype=bool)
    return unit_starts(first, starts, seed, fixed)


def unit_starts(
    first: np.ndarray, starts: int, seed: int, fixed: np.ndarray | None = None
) -> np.ndarray:
    """(starts, k) points of the unit box: `first`, then seeded uniform draws, the
    `fixed` coordinates of every draw at first's."""
    rng = np.random.default_rng(seed)
    drawn = rng.uniform(0.0, 1.0, (max(starts - 1, 0), first.size))
    if fixed is not None:
        drawn[:, fixed] = first[fixed]
    return np.vstack([first, drawn])


def _searches(
    replay: Replay, params: list[Parameter], delays: list[int | None], search: Search
) -> list[tuple[int | None, Callable[[Ask[Candidate, np.ndarray]], tuple[np.ndarray, float]]]]:
    """(delay, search) of every search, in the order they once ran one after the other:
    by delay, then by start."""
    if search.method == CMAES:
        dims, seed, generations = len(params), search.seed, search.cmaes_generations
        return [
            (delay, partial(cmaes_from, dims=dims, delay=delay, seed=seed, generations=generations))
            for delay in delays
        ]
    unit_starts = _starts(params, replay.scenario, search.starts, search.seed)
    return [(d, partial(least_squares_from, delay=d, u0=u0)) for d in delays for u0 in unit_starts]


def _search(
    replay: Replay,
    params: list[Parameter],
    delays: list[int | None],
    search: Search,
) -> tuple[np.ndarray, np.ndarray, int | None]:
    """(u, jacobian, delay) of the best fit over the delays, every delay's and start's
    search side by side (`ident.side_by_side`)."""
    if search.progress is not None:
        enumerated = [d for d in delays if d is not None]
        search.progress(
            f"fitting at delays {enumerated[0]} to {enumerated[-1]} steps side by side"
            if enumerated
            else "fitting"
        )

    def evaluate(candidates: Sequence[Candidate]) -> list[np.ndarray]:
        return replay.residuals(params, candidates)

    if not params:
        residuals = evaluate([(np.zeros(0), delay) for delay in delays])
        fits, order = [(np.zeros(0), 0.5 * float(r @ r)) for r in residuals], delays
    else:
        tasks = _searches(replay, params, delays, search)
        fits, _ = side_by_side([task for _, task in tasks], evaluate)
        order = [delay for delay, _ in tasks]
    best = cheapest(fits)
    u, delay = fits[best][0], order[best]
    if not params:
        return u, np.zeros((replay.log.samples, 0)), delay
    return u, Differenced(evaluate, delay).jacobian(u), delay


def identify(
    base: Scenario,
    log: RobotLog,
    controller: str,
    gains: dict[str, float],
    fit: Sequence[str],
    *,
    method: Method = "least_squares",
    starts: int = 3,
    max_delay_steps: int = 5,
    seed: int = 0,
    cmaes_generations: int = 30,
    progress: Callable[[str], None] | None = None,
    force: bool = False,
    start: Start = "rest",
) -> FitResult:
    """Fit the named parameters of `base` to the first part of the log, and accept the
    fit by the checks of `ident.gate` on the whole log; FitError if it does not converge,
    GateError if a check fails (unless `force`: then the record says which failed).
    `start`: the replay starts at rest, or running as the log does (then the command at
    its first sample is fitted too, `ident.initial_state`)."""
    from gaintune.sim.plant import command_torque_limit_nm
    from gaintune.sim.robot import joint_limits

    if not fit:
        raise FitError("--fit: name at least one parameter")
    limits = joint_limits(base.robot, base.joint, base.torque_limit_nm)
    params = parameters(base, fit, limits.torque_nm)
    fit_samples = log.samples - round(VALIDATION_FRACTION * log.samples)
    replay = Replay(base, head(log, fit_samples), (controller, gains), start)
    if start == "running":
        command_limit_nm = command_torque_limit_nm(base, base.joint)
        params += initial_state_parameters(replay.scenario, command_limit_nm)
    delays: list[int | None] = list(range(max_delay_steps + 1)) if "delay" in fit else [None]
    search = Search(method, starts, seed, cmaes_generations, progress)
    u, jac, delay = _search(replay, params, delays, search)
    whole = Replay(base, log, (controller, gains), start)
    scenario = whole.candidate(params, u, delay)
    simulated = whole.simulate(scenario)
    assessed = assess(simulated, log, fit_samples)
    refused = failed(assessed.checks)
    if refused and not force:
        # a log cut from a running robot replayed from rest fails this way
        hint = [] if start == "running" else [RUNNING_HINT]
        raise refusal(refused, hint)
    require_determined(params, jac)
    covariance, bandwidth = hac_covariance(jac, assessed.residual_rad[:fit_samples])
    fitted = fitted_values(params, u, covariance)
    if delay is not None:
        fitted["delay"] = FittedValue(
            value=float(delay), ci95_low=float(delay), ci95_high=float(delay), unit="steps"
        )
    record = calibration_record(log, fitted, assessed, bandwidth, refused)
    calibrated = calibrated_scenario(base, scenario, fitted, record)
    return FitResult(
        scenario=calibrated,
        fitted=fitted,
        rms_residual_rad=assessed.rms_residual_rad,
        r_squared=assessed.r_squared,
        simulated_rad=simulated,
        log=log,
        evaluations=replay.evaluations + whole.evaluations,
        assessment=assessed,
    )


def require_determined(params: Sequence[Bounded], jac: np.ndarray) -> None:
    """FitError if the Jacobian leaves a parameter, or a combination, undetermined."""
    if params and np.linalg.cond(jac.T @ jac) > 1e14:
        flat = [p.name for p, column in zip(params, jac.T, strict=True) if not np.any(column)]
        raise FitError(
            "fit: the log does not determine "
            + (", ".join(flat) if flat else "the parameters apart (they act alike)")
            + "; excite the joint more (gaintune excite) or fit fewer parameters"
        )


def fitted_values(
    params: Sequence[Bounded], u: np.ndarray, covariance: np.ndarray
) -> dict[str, FittedValue]:
    """Each parameter's value at u and its 95 % interval from the covariance in the unit
    box (mapped through the parameter's scale, so a log-scaled one's is asymmetric)."""
    if not params:
        return {}
    sigma = np.sqrt(np.diag(covariance))
    out: dict[str, FittedValue] = {}
    for p, x, s in zip(params, u, sigma, strict=True):
        value = p.value(float(x))
        low, high = (p.value(float(np.clip(x + d * Z95 * s, 0.0, 1.0))) for d in (-1.0, 1.0))
        out[p.name] = FittedValue(value=value, ci95_low=low, ci95_high=high, unit=p.unit)
    return out


def calibrated_scenario(
    base: Scenario, fitted_scenario: Scenario, fitted: dict[str, FittedValue], record: Calibration
) -> Scenario:
    """The base scenario (its own reference, noise and disturbances) with the fitted
    plant values and the record of the fit."""
    fields: dict[str, Any] = {}
    f = fitted_scenario
    if "coulomb" in fitted or "viscous" in fitted:
        fields["friction"] = Friction(
            coulomb_nm=f.friction.coulomb_nm,
            viscous_nm_s=f.friction.viscous_nm_s,
            feedforward_fraction=base.friction.feedforward_fraction,
        ).model_dump()
    if "inertia_scale" in fitted:
        fields["inertia_scale"] = f.inertia_scale
    if "actuator" in fitted:
        fields["actuator_gain"] = f.actuator_gain
    if "delay" in fitted:
        fields["control_delay_steps"] = f.control_delay_steps
    if "payload_mass" in fitted:
        fields["payload"] = None if f.payload is None else f.payload.model_dump()
    return base.replace(**fields, calibration=record.model_dump())
