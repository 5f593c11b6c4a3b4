"""What a report case is: a study evaluated with the nominal gains, into a typed summary
that knows its report.json entry, its report.md section and its figures.

    summary = CASES[name].evaluate(context)   # simulate
    summary.json()                            # report.json[name]
    summary.markdown()                        # its lines of report.md
    summary.figures()                         # what to draw (`Responses`, `Sweep`)

A case is one module of this package with an `evaluate` and its summary class, and one
line in `report.CASES`. Figures are data; `gaintune report` draws them.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import KW_ONLY, dataclass
from typing import Any, Protocol

from gaintune.sim.objective import ObjectiveWeights
from gaintune.sim.runner import SimResult, simulate
from gaintune.sim.scenario import Scenario
from gaintune.tuner.study import Study


def with_fixed(study: Study, controller: str, gains: dict[str, float]) -> dict[str, float]:
    """Gains with a case study's fixed values (e.g. xi = 0 for GPIO + PD)."""
    overrides = study.spec.search_space.get(controller, {})
    fixed = {name: o.fixed for name, o in overrides.items() if o.fixed is not None}
    return {**gains, **fixed}


@dataclass(frozen=True)
class Context:
    """What every case gets: its study, each controller's nominal gains, the objective."""

    study: Study
    gains: dict[str, dict[str, float]]
    weights: ObjectiveWeights

    def case_gains(self, controller: str) -> dict[str, float]:
        return with_fixed(self.study, controller, self.gains[controller])

    @property
    def controllers(self) -> list[str]:
        return [c for c in self.study.spec.controllers if c in self.gains]

    def evaluate(self, scenario: Scenario) -> list[SimResult]:
        """Every controller's recorded run of one scenario."""
        return [
            simulate(scenario, c, self.case_gains(c), weights=self.weights, record=True)
            for c in self.controllers
        ]


@dataclass(frozen=True)
class Responses:
    """A figure of the controllers' responses on one scenario (`fig_<name>.png`)."""

    name: str
    runs: list[SimResult]


@dataclass(frozen=True)
class Sweep:
    """A figure of one figure of merit against a swept value, one line per series."""

    name: str
    values: list[float]
    series: dict[str, list[float | None]]
    xlabel: str
    title: str
    _: KW_ONLY
    log_x: bool = False
    bound: float | None = None
    ylabel: str = "max steady-state error (deg)"


Figure = Responses | Sweep


class Summary(Protocol):
    def json(self) -> dict[str, Any]: ...

    def markdown(self) -> list[str]: ...

    def figures(self) -> list[Figure]: ...


@dataclass(frozen=True)
class Case:
    name: str
    evaluate: Callable[[Context], Summary]


def fmt(value: Any, pattern: str = "{:.4g}") -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "-"
    return pattern.format(value)


def worst(values: Sequence[float | None]) -> float | None:
    finite = [v for v in values if v is not None]
    return max(finite, default=None)
