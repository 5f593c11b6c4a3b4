"""The record of where a calibrated scenario's plant values come from (`gaintune
identify`): each fitted value with its interval, and the fit's acceptance checks. The
simulation does not read it."""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import Field

from gaintune.sim.strict import Strict


class FittedValue(Strict):
    value: float
    # the 95 % confidence interval, from the fit's Jacobian (of a reference log's fit:
    # Newey-West's, which holds for a coloured residual)
    ci95_low: float
    ci95_high: float
    unit: str


class FitCheck(Strict):
    """One acceptance check of a fit (`gaintune.ident.gate`): its figure, the threshold
    and whether it passed."""

    figure: float
    threshold: float
    passed: bool


class Calibration(Strict):
    """Where a calibrated scenario's values come from (`gaintune identify`); a record
    only, the simulation does not read it."""

    log: str
    samples: Annotated[int, Field(ge=0)]
    # what the fit matched: the simulated angle to a log of the reference followed
    # (its R^2 that of the tracking error), or the torque to a log of the torque applied
    matched: Literal["angle", "torque"] = "angle"
    rms_residual_rad: float | None = None
    rms_residual_nm: float | None = None
    r_squared: float
    fitted: dict[str, FittedValue]
    # a reference log's fit: the samples fitted (the rest held out for validation), the
    # fitted part's residual whiteness (Ljung-Box over `whiteness_lags`), the intervals'
    # Newey-West bandwidth, the acceptance checks, and the lines of the checks that failed
    # if `identify --force` wrote it anyway (empty: it passed)
    fit_samples: Annotated[int, Field(ge=0)] | None = None
    whiteness_lags: Annotated[int, Field(ge=1)] | None = None
    ljung_box_q: float | None = None
    ljung_box_p: float | None = None
    interval_bandwidth_samples: Annotated[int, Field(ge=0)] | None = None
    checks: dict[str, FitCheck] = Field(default_factory=dict)
    forced: list[str] = Field(default_factory=list)
