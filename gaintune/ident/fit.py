"""Identification: the plant parameters under which the simulated closed loop replays a
robot's log.

The log's reference drives the same kernels a tuning job runs (`sim.simulate`), with
the controller and gains that ran on the robot, and the simulated angle is compared with
the recorded one: an output-error fit (Ljung, "System Identification", ch. 7). The
continuous parameters live in a unit box (log-scaled where they are scales), fitted by
`scipy.optimize.least_squares` from several seeded starts, or by CMA-ES (`cmaes`) where
the cost is not smooth; the whole-step delay is enumerated, each delay fitted in turn.

The fit's R^2 is that of the tracking error q - r, the part of the response the plant
shapes (q alone would score well for any plant the controller makes follow r).

The 95 % intervals come from the Jacobian at the optimum, cov = s^2 (J^T J)^-1 with s^2
the residual variance; they assume white residuals, so they are optimistic when the
residual is coloured (model error), which the R^2 and the plot show.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from scipy.optimize import least_squares

from gaintune.ident.log import RobotLog
from gaintune.sim.errors import InputError
from gaintune.sim.robot import home_angle
from gaintune.sim.runner import simulate
from gaintune.sim.scenario import (
    Calibration,
    FittedValue,
    Friction,
    Payload,
    Scenario,
    TableReference,
)

Method = Literal["least_squares", "cmaes"]
METHODS: tuple[Method, ...] = ("least_squares", "cmaes")  # `identify --method`
MIN_R_SQUARED = 0.9
Z95 = 1.959963984540054


class FitError(InputError):
    """A fit that did not converge, or a parameter the log cannot determine."""


@dataclass(frozen=True)
class Parameter:
    """One fitted plant parameter: its bounds, scale and where it goes in the scenario."""

    name: str
    unit: str
    low: float
    high: float
    log: bool
    apply: Callable[[Scenario, float], Scenario]
    read: Callable[[Scenario], float]  # the scenario's value: where the first start is

    def value(self, u: float) -> float:
        if self.log:
            return float(
                math.exp(math.log(self.low) + u * (math.log(self.high) - math.log(self.low)))
            )
        return self.low + u * (self.high - self.low)

    def unit_of(self, value: float) -> float:
        if self.log:
            return (math.log(value) - math.log(self.low)) / (
                math.log(self.high) - math.log(self.low)
            )
        return (value - self.low) / (self.high - self.low)


def r_squared_of(ss_res: float, observed: np.ndarray) -> float:
    """1 - SS_res / SS_tot of the observed values; -inf where they do not vary: there is
    nothing to explain, and any minimum R^2 refuses the fit."""
    ss_tot = float(np.sum((observed - observed.mean()) ** 2))
    return 1.0 - ss_res / ss_tot if ss_tot > 0 else -math.inf


def with_friction(sc: Scenario, **change: float) -> Scenario:
    return sc.model_copy(update={"friction": sc.friction.model_copy(update=change)})


def with_payload_mass(sc: Scenario, mass_kg: float, frame: str) -> Scenario:
    # a payload held throughout the log; below a gram it is no payload
    payload = Payload(mass_kg=mass_kg, t_s=0.0, frame=frame) if mass_kg > 1e-3 else None
    return sc.model_copy(update={"payload": payload})


def simulated_friction(sc: Scenario) -> tuple[float, float]:
    """The friction the scenario simulates: its own, else the robot's defaults."""
    from gaintune.sim.robot import joint_drive, joint_index

    i = joint_index(sc.robot, sc.joint)
    coulomb, viscous, _ = joint_drive(
        sc.robot, i, sc.friction.coulomb_nm, sc.friction.viscous_nm_s, sc.torque_limit_nm
    )
    return coulomb, viscous


def _payload_mass(sc: Scenario) -> float:
    return sc.payload.mass_kg if sc.payload is not None else 0.0


def _coulomb(sc: Scenario) -> float:
    return simulated_friction(sc)[0]


def _viscous(sc: Scenario) -> float:
    return simulated_friction(sc)[1]


def parameters(base: Scenario, names: Sequence[str], torque_limit_nm: float) -> list[Parameter]:
    """The continuous parameters named in `--fit` (delay is enumerated apart), bounded
    by the joint's torque limit where they are torques."""
    frame = base.payload.frame if base.payload is not None else "tool0"
    tau = torque_limit_nm
    known = {
        p.name: p
        for p in (
            Parameter("coulomb", "Nm", 0.0, 0.5 * tau, False,
                      lambda sc, v: with_friction(sc, coulomb_nm=v), _coulomb),
            Parameter("viscous", "Nm s/rad", 0.0, 2.0 * tau, False,
                      lambda sc, v: with_friction(sc, viscous_nm_s=v), _viscous),
            Parameter("inertia_scale", "", 0.1, 10.0, True,
                      lambda sc, v: sc.model_copy(update={"inertia_scale": v}),
                      lambda sc: sc.inertia_scale),
            Parameter("payload_mass", "kg", 0.0, 20.0, False,
                      lambda sc, v: with_payload_mass(sc, v, frame), _payload_mass),
            Parameter("actuator", "", 0.2, 5.0, True,
                      lambda sc, v: sc.model_copy(update={"actuator_gain": v}),
                      lambda sc: sc.actuator_gain),
        )
    }  # fmt: skip
    unknown = [n for n in names if n not in known and n != "delay"]
    if unknown:
        raise FitError(
            f"--fit: unknown parameter(s) {', '.join(unknown)}; "
            f"parameters: {', '.join([*known, 'delay'])}"
        )
    return [known[n] for n in known if n in names]


@dataclass(frozen=True)
class FitResult:
    scenario: Scenario  # the base with the fitted values
    fitted: dict[str, FittedValue]
    rms_residual_rad: float
    r_squared: float
    simulated_rad: np.ndarray
    log: RobotLog
    evaluations: int


class Replay:
    """The base scenario driven by the log's reference, simulated under candidate values."""

    def __init__(self, base: Scenario, log: RobotLog, controller: str, gains: dict[str, float]):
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
        self.log, self.controller, self.gains = log, controller, gains
        self.evaluations = 0

    def simulate(self, scenario: Scenario) -> np.ndarray:
        self.evaluations += 1
        run = simulate(scenario, self.controller, self.gains, record=True)
        if not run.success[0]:
            return np.full(self.log.samples, np.nan)
        return run.position_rad[0][: self.log.samples]

    def candidate(self, params: list[Parameter], u: np.ndarray, delay: int | None) -> Scenario:
        sc = self.scenario
        for p, x in zip(params, u, strict=True):
            sc = p.apply(sc, p.value(float(np.clip(x, 0.0, 1.0))))
        if delay is not None:
            sc = sc.model_copy(update={"control_delay_steps": delay})
        return sc

    def residual(self, params: list[Parameter], u: np.ndarray, delay: int | None) -> np.ndarray:
        q = self.simulate(self.candidate(params, u, delay))
        # a diverged candidate: a large finite residual keeps least_squares going
        return np.nan_to_num(q - self.log.position_rad, nan=10.0)


def _least_squares(
    replay: Replay, params: list[Parameter], delay: int | None, starts: np.ndarray
) -> tuple[np.ndarray, float, np.ndarray]:
    """(u, cost, jacobian) of the best start."""
    best: tuple[np.ndarray, float, np.ndarray] | None = None
    for u0 in starts:
        fit = least_squares(
            lambda u: replay.residual(params, u, delay),
            u0,
            bounds=(0.0, 1.0),
            diff_step=1e-4,
            x_scale="jac",
            xtol=1e-10,
            ftol=1e-12,
            max_nfev=200,
        )
        if best is None or fit.cost < best[1]:
            best = (fit.x, float(fit.cost), fit.jac)
    assert best is not None
    return best


def _cmaes(
    replay: Replay, params: list[Parameter], delay: int | None, seed: int, generations: int
) -> tuple[np.ndarray, float, np.ndarray]:
    from cmaes import CMA

    optimizer = CMA(
        mean=np.full(len(params), 0.5),
        sigma=0.3,
        bounds=np.tile([0.0, 1.0], (len(params), 1)),
        seed=seed,
    )
    best_u, best_cost = np.full(len(params), 0.5), math.inf
    for _ in range(generations):
        told = []
        for _ in range(optimizer.population_size):
            u = optimizer.ask()
            cost = 0.5 * float(np.sum(replay.residual(params, u, delay) ** 2))
            told.append((u, cost))
            if cost < best_cost:
                best_u, best_cost = u, cost
        optimizer.tell(told)
    # polish and take the Jacobian where CMA-ES stopped
    return _least_squares(replay, params, delay, best_u[None, :])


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
) -> FitResult:
    """Fit the named parameters of `base` to the log; FitError if it does not converge."""
    from gaintune.sim.robot import joint_limits

    if not fit:
        raise FitError("--fit: name at least one parameter")
    limits = joint_limits(base.robot, base.joint, base.torque_limit_nm)
    params = parameters(base, fit, limits.torque_nm)
    replay = Replay(base, log, controller, gains)
    delays: list[int | None] = list(range(max_delay_steps + 1)) if "delay" in fit else [None]
    rng = np.random.default_rng(seed)
    # the base scenario's values first (the model before calibration), then random ones
    first = [p.unit_of(p.read(replay.scenario)) for p in params]
    unit_starts = np.vstack(
        [np.clip(first, 0.0, 1.0), rng.uniform(0.0, 1.0, (max(starts - 1, 0), len(params)))]
    )
    best: tuple[np.ndarray, float, np.ndarray, int | None] | None = None
    for delay in delays:
        if progress is not None:
            progress(f"delay {delay} steps" if delay is not None else "fitting")
        if not params:
            r = replay.residual([], np.zeros(0), delay)
            u, cost, jac = np.zeros(0), 0.5 * float(r @ r), np.zeros((r.size, 0))
        elif method == "cmaes":
            u, cost, jac = _cmaes(replay, params, delay, seed, cmaes_generations)
        else:
            u, cost, jac = _least_squares(replay, params, delay, unit_starts)
        if best is None or cost < best[1]:
            best = (u, cost, jac, delay)
    assert best is not None
    u, cost, jac, delay = best
    scenario = replay.candidate(params, u, delay)
    simulated = replay.simulate(scenario)
    residual = simulated - log.position_rad
    n, k = log.samples, len(params)
    ss_res = float(np.nansum(residual**2)) if np.all(np.isfinite(simulated)) else math.inf
    # R^2 of the tracking error q - r, not of q: a closed loop that tracks well makes q
    # follow r whatever the plant, so only the error says how much of it the model explains
    r_squared = r_squared_of(ss_res, log.position_rad - log.reference_rad)
    if not r_squared >= MIN_R_SQUARED:
        raise FitError(
            f"fit: did not converge: the fitted plant explains R^2 = {r_squared:.3g} < "
            f"{MIN_R_SQUARED} of the tracking error (RMS residual "
            f"{math.sqrt(ss_res / n):.3g} rad); check the controller and gains that ran, the "
            "base scenario, or fit more parameters"
        )
    fitted = _fitted(params, u, jac, ss_res / max(n - k, 1))
    if delay is not None:
        fitted["delay"] = FittedValue(
            value=float(delay), ci95_low=float(delay), ci95_high=float(delay), unit="steps"
        )
    record = Calibration(
        log=log.path,
        samples=log.samples,
        rms_residual_rad=math.sqrt(ss_res / n),
        r_squared=r_squared,
        fitted=fitted,
    )
    calibrated = calibrated_scenario(base, scenario, fitted, record)
    return FitResult(
        calibrated, fitted, math.sqrt(ss_res / n), r_squared, simulated, log, replay.evaluations
    )


def _fitted(
    params: list[Parameter], u: np.ndarray, jac: np.ndarray, variance: float
) -> dict[str, FittedValue]:
    if not params:
        return {}
    jtj = jac.T @ jac
    if np.linalg.cond(jtj) > 1e14:
        flat = [p.name for p, column in zip(params, jac.T, strict=True) if not np.any(column)]
        raise FitError(
            "fit: the log does not determine "
            + (", ".join(flat) if flat else "the parameters apart (they act alike)")
            + "; excite the joint more (gaintune excite) or fit fewer parameters"
        )
    sigma = np.sqrt(np.diag(np.linalg.inv(jtj)) * variance)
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
