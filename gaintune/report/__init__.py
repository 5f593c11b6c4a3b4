"""The paper's cases (section 4.2) and ours: tune on the nominal case, keep the gains,
evaluate every case study of a folder (`case:` in each file), one module per case.

- nominal: every controller tuned (or its gains loaded) on the nominal study; Table 1's
  t_r, M_p, t_s, e_ss on the square wave and the tracking of the sine.
- disturbance: the same gains under d1 + d2 + d3; the steady-state max tracking error.
- mismatch: b0 swept from 0.1x to 10x; the spread (max - min) of the max error.
- noise: the GPIO loop with PD feedback across SNR levels; the lowest stable SNR.
- delay (ours): the disturbance case with 0, 1, 2 ... control periods of delay.
- robustness (ours): every margin of the gains, and their sensitivity (claim 3).

`gaintune report` writes report.md, report.json and the figures.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from gaintune.report import delay, disturbance, mismatch, noise, nominal, robustness
from gaintune.report.case import Case, Context, Summary, with_fixed
from gaintune.sim.controllers import get_controller
from gaintune.sim.errors import InputError
from gaintune.tuner.best_gains import read_best_gains
from gaintune.tuner.results import TuneResult
from gaintune.tuner.study import Study, load_study
from gaintune.tuner.tuning import run_tuning

CASES: dict[str, Case] = {
    case.name: case
    for case in (
        Case("nominal", nominal.evaluate),
        Case("disturbance", disturbance.evaluate),
        Case("mismatch", mismatch.evaluate),
        Case("noise", noise.evaluate),
        Case("delay", delay.evaluate),
        Case("robustness", robustness.evaluate),
    )
}

Progress = Callable[[str], None]


@dataclass
class Report:
    gains: dict[str, dict[str, float]]
    tuning: dict[str, TuneResult]
    summaries: dict[str, Summary] = field(default_factory=dict)  # case -> summary

    @property
    def cases(self) -> dict[str, dict[str, Any]]:
        """report.json's entry of every case."""
        return {name: summary.json() for name, summary in self.summaries.items()}

    @property
    def torque_budgets(self) -> dict[str, dict[str, Any]]:
        budgets: dict[str, dict[str, Any]] = {}
        for summary in self.summaries.values():
            budgets.update(getattr(summary, "budgets", {}))
        return budgets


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
    *,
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
            gains[controller] = with_fixed(study, controller, get_controller(controller).defaults())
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


def run_report(
    folder: Path,
    *,
    gains_from: Path | None = None,
    iterations: int | None = None,
    particles: int | None = None,
    progress: Progress = lambda _: None,
    defaults: bool = False,
    seed: int | None = None,
) -> Report:
    studies = load_cases(folder)
    nominal_study = studies["nominal"]
    weights = nominal_study.tune_spec(nominal_study.spec.controllers[0]).weights
    gains, tuning = nominal_gains(
        nominal_study,
        gains_from,
        iterations=iterations,
        particles=particles,
        progress=progress,
        defaults=defaults,
        seed=seed,
    )
    report = Report(gains, tuning)
    for name, case in CASES.items():
        study = studies.get(name)
        if study is None:
            continue
        progress(f"case {name}")
        report.summaries[name] = case.evaluate(Context(study, gains, weights))
    return report
