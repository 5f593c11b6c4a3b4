"""The paper's four cases (section 4.2): tune on the nominal case, keep the gains, evaluate.

- nominal: every controller tuned (or its gains loaded) on the nominal study; Table 1's
  t_r, M_p, t_s, e_ss on the square wave and the tracking of the sine.
- disturbance: the same gains under d1 + d2 + d3; the steady-state max tracking error.
- mismatch: b0 swept from 0.1x to 10x; the spread (max - min) of the max error.
- noise: the GPIO loop with PD feedback across SNR levels; the lowest stable SNR.
- delay (not in the paper): the disturbance case with 0, 1, 2 ... control periods between
  command and actuator; how much margin the tuned gains leave.
Numbers only; `gaintune report` turns them into report.md, report.json and figures.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from sim.controllers import get_controller
from sim.errors import InputError
from sim.feasibility import torque_budget
from sim.objective import ObjectiveWeights
from sim.runner import SimResult, simulate
from sim.scenario import Scenario
from tuner.export import read_best_gains
from tuner.loop import TuneResult, run_tuning
from tuner.study import Study, load_study

CASES = ("nominal", "disturbance", "mismatch", "noise", "delay")
# Paper, section 4.2: the steady-state max tracking error of joint 3 under d1 + d2 + d3 (deg)
PAPER_DISTURBANCE_MAX_ERROR_DEG = {"pid": 1.43, "ladrc": 0.65, "smc": 0.054, "dosmc": 0.011}
# Paper, Fig. 10: how much the max error varies over b0 from 0.1x to 10x (deg)
PAPER_MISMATCH_SPREAD_DEG = {"ladrc": 4.5, "dosmc": 0.1}
PAPER_MIN_STABLE_SNR_DB = 40.0


@dataclass
class SweepPoint:
    value: float
    metrics: dict[str, dict[str, Any]]  # controller -> metrics (JSON keys)


@dataclass
class Report:
    gains: dict[str, dict[str, float]]
    tuning: dict[str, TuneResult]
    cases: dict[str, dict[str, Any]] = field(default_factory=dict)
    runs: dict[str, list[SimResult]] = field(default_factory=dict)  # scenario -> results
    sweeps: dict[str, list[SweepPoint]] = field(default_factory=dict)
    torque_budgets: dict[str, dict[str, Any]] = field(default_factory=dict)  # per scenario


Progress = Callable[[str], None]


def load_cases(folder: Path) -> dict[str, Study]:
    """The studies of a folder by their `case`, e.g. studies/paper."""
    studies: dict[str, Study] = {}
    for path in sorted(folder.glob("*.yaml")):
        study = load_study(path)
        if study.spec.case is not None:
            studies[study.spec.case] = study
    if "nominal" not in studies:
        raise InputError(f"{folder}: no study with case: nominal (the gains are tuned there)")
    return studies


def nominal_gains(
    study: Study,
    gains_from: Path | None,
    iterations: int | None,
    particles: int | None,
    progress: Progress,
    defaults: bool = False,
    seed: int | None = None,
) -> tuple[dict[str, dict[str, float]], dict[str, TuneResult]]:
    """Each controller's gains: loaded from `gains_from/<controller>.yaml`, or tuned, or
    (with `defaults`) the declared defaults with the study's fixed values."""
    gains: dict[str, dict[str, float]] = {}
    tuning: dict[str, TuneResult] = {}
    for controller in study.spec.controllers:
        if defaults:
            gains[controller] = _case_gains(
                study, controller, get_controller(controller).defaults()
            )
            continue
        if gains_from is not None:
            best = read_best_gains(gains_from / f"{controller}.yaml")
            if best.controller != controller:
                raise InputError(f"{gains_from / controller}.yaml holds {best.controller} gains")
            gains[controller] = best.joint_gains()
            progress(f"{controller}: gains loaded from {gains_from}")
            continue
        spec = study.tune_spec(controller, iterations=iterations, particles=particles, seed=seed)
        progress(f"{controller}: tuning, {spec.particles} particles x {spec.iterations} iterations")
        tuning[controller] = run_tuning(spec)
        gains[controller] = tuning[controller].best_gains
    return gains, tuning


def _case_gains(study: Study, controller: str, gains: dict[str, float]) -> dict[str, float]:
    """Nominal gains with the case's fixed values (e.g. xi = 0 for GPIO + PD)."""
    overrides = study.spec.search_space.get(controller, {})
    fixed = {name: o.fixed for name, o in overrides.items() if o.fixed is not None}
    return {**gains, **fixed}


def _evaluate(
    study: Study, scenario: Scenario, gains: dict[str, dict[str, float]], weights: ObjectiveWeights
) -> list[SimResult]:
    return [
        simulate(scenario, c, _case_gains(study, c, gains[c]), weights=weights, record=True)
        for c in study.spec.controllers
        if c in gains
    ]


def _swept(scenario: Scenario, field_name: str, value: float) -> Scenario:
    if field_name == "inertia_mismatch":
        return scenario.replace(name=f"{scenario.name}@{value:g}", inertia_mismatch=value)
    if field_name == "control_delay_steps":
        if value != int(value):
            raise InputError(f"sweep.values: control_delay_steps takes whole steps, got {value}")
        return scenario.replace(
            name=f"{scenario.name}@{value:g}steps", control_delay_steps=int(value)
        )
    key = field_name.split(".", 1)[1]
    noise = {**(scenario.noise.model_dump() if scenario.noise else {}), key: value}
    return scenario.replace(name=f"{scenario.name}@{value:g}dB", noise=noise)


def run_report(
    folder: Path,
    gains_from: Path | None = None,
    iterations: int | None = None,
    particles: int | None = None,
    progress: Progress = lambda _: None,
    defaults: bool = False,
    seed: int | None = None,
) -> Report:
    studies = load_cases(folder)
    nominal = studies["nominal"]
    weights = nominal.tune_spec(nominal.spec.controllers[0]).weights
    gains, tuning = nominal_gains(
        nominal, gains_from, iterations, particles, progress, defaults, seed
    )
    report = Report(gains, tuning)
    for case in CASES:
        study = studies.get(case)
        if study is None:
            continue
        progress(f"case {case}")
        if study.spec.sweep is None:
            per_controller: dict[str, dict[str, Any]] = {c: {} for c in study.spec.controllers}
            for scenario in study.scenarios:
                budget = torque_budget(scenario)
                report.torque_budgets[scenario.name] = {
                    **asdict(budget),
                    "feasible": budget.feasible,
                }
                runs = _evaluate(study, scenario, gains, weights)
                report.runs[scenario.name] = runs
                for r in runs:
                    per_controller[r.controller][scenario.name] = r.sample()
            report.cases[case] = _summarise(case, per_controller)
        else:
            report.sweeps[case] = _sweep(study, gains, weights)
            report.cases[case] = _summarise_sweep(case, study, report.sweeps[case])
    return report


def _sweep(
    study: Study, gains: dict[str, dict[str, float]], weights: ObjectiveWeights
) -> list[SweepPoint]:
    assert study.spec.sweep is not None
    points = []
    for value in study.spec.sweep.values:
        metrics: dict[str, dict[str, Any]] = {}
        for scenario in study.scenarios:
            for r in _evaluate(
                study, _swept(scenario, study.spec.sweep.field, value), gains, weights
            ):
                metrics[r.controller] = r.sample()
        points.append(SweepPoint(value, metrics))
    return points


def _summarise(case: str, per_controller: dict[str, dict[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for controller, scenarios in per_controller.items():
        entry: dict[str, Any] = {"scenarios": scenarios}
        first = next(iter(scenarios.values()))
        entry.update(first)  # the case's first scenario's metrics, at the top level
        if case == "disturbance":
            entry["max_steady_error_deg"] = max(
                (
                    m["max_steady_error_deg"]
                    for m in scenarios.values()
                    if m["max_steady_error_deg"] is not None
                ),
                default=None,
            )
            entry["paper_max_steady_error_deg"] = PAPER_DISTURBANCE_MAX_ERROR_DEG.get(controller)
        out[controller] = entry
    return out


def _summarise_sweep(case: str, study: Study, points: list[SweepPoint]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    values = [p.value for p in points]
    for controller in study.spec.controllers:
        errors = [p.metrics[controller]["max_steady_error_deg"] for p in points]
        successes = [p.metrics[controller]["success"] for p in points]
        entry: dict[str, Any] = {
            "values": values,
            "max_steady_error_deg": errors,
            "chattering_nm": [p.metrics[controller]["chattering_nm"] for p in points],
            "success": successes,
        }
        finite = [e for e in errors if e is not None]
        if case == "mismatch":
            entry["error_spread_deg"] = (
                max(finite) - min(finite) if len(finite) == len(errors) else None
            )
            entry["paper_error_spread_deg"] = PAPER_MISMATCH_SPREAD_DEG.get(controller)
        if case == "noise":
            bound = study.spec.stability_bound_deg
            stable = [
                ok and e is not None and e < bound for ok, e in zip(successes, errors, strict=True)
            ]
            entry["stable"] = stable
            entry["min_stable_snr_db"] = _lowest_stable(values, stable)
            entry["paper_min_stable_snr_db"] = PAPER_MIN_STABLE_SNR_DB
            entry["stability_bound_deg"] = bound
        out[controller] = entry
    if case == "noise":
        out["min_stable_snr_db"] = min(
            (e["min_stable_snr_db"] for e in out.values() if e["min_stable_snr_db"] is not None),
            default=None,
        )
    return out


def _lowest_stable(values: list[float], stable: list[bool]) -> float | None:
    """The lowest value from which every higher value is stable too."""
    lowest = None
    for value, ok in sorted(zip(values, stable, strict=True), reverse=True):
        if not ok:
            break
        lowest = value
    return lowest
