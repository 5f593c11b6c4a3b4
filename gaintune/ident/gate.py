"""The acceptance gate of a reference-log fit: whether the fitted plant is the robot's.

R^2 alone lets wrong models through: a log that starts mid-recovery fitted an inertia of
2.05 against 1.3 at R^2 0.947. Three checks, each a figure against a threshold:

- `r_squared`: how much of the tracking error q - r the fitted plant explains, over the
  whole log (at least `MIN_R_SQUARED`).
- `whiteness`: the share of the fit's residual that its own past predicts
  (`uncertainty.whiteness`). A right model leaves the sensor's noise, white; a wrong
  one leaves a coloured residual that follows the response. At most
  `MAX_PREDICTABLE_SHARE`: half, where the model's error is as large as the noise.
- `validation`: the fitted plant's prediction of the log's last `VALIDATION_FRACTION`,
  which the fit never saw, as its RMS residual over the fitted part's. A right model
  predicts new samples as well as those it was fitted to (the ratio is about 1); values
  that only compensate a wrong structure on the fitted part do not carry over. At most
  `MAX_VALIDATION_RATIO`.

A fit that fails any is refused with one line per failed check (`GateError`); with
`force` it is kept, and its calibration record lists the failed lines.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gaintune.ident.log import RobotLog
from gaintune.ident.uncertainty import Whiteness, whiteness
from gaintune.sim.calibration import Calibration, FitCheck, FittedValue
from gaintune.sim.errors import InputError

MIN_R_SQUARED = 0.9
MAX_PREDICTABLE_SHARE = 0.5
VALIDATION_FRACTION = 0.25
MAX_VALIDATION_RATIO = 1.5


class FitError(InputError):
    """A fit that did not converge, or a parameter the log cannot determine."""


class GateError(FitError):
    """A fit that failed the acceptance gate; the message has one line per failed check."""


@dataclass(frozen=True)
class Check:
    """One acceptance check: its figure, the threshold, and what to do if it fails."""

    name: str
    figure: float
    threshold: float
    passed: bool
    line: str  # says what failed, by how much, and what to do; shown only if failed


def r_squared_of(ss_res: float, observed: np.ndarray) -> float:
    """1 - SS_res / SS_tot of the observed values; -inf where they do not vary: there is
    nothing to explain, and any minimum R^2 refuses the fit."""
    ss_tot = float(np.sum((observed - observed.mean()) ** 2))
    return 1.0 - ss_res / ss_tot if ss_tot > 0 else -math.inf


def r_squared_check(r_squared: float, rms_residual_rad: float) -> Check:
    return Check(
        "r_squared",
        r_squared,
        MIN_R_SQUARED,
        r_squared >= MIN_R_SQUARED,  # NaN fails
        f"R^2: did not converge: the fitted plant explains R^2 = {r_squared:.3g} < "
        f"{MIN_R_SQUARED} of the tracking error (RMS residual {rms_residual_rad:.3g} rad); "
        "check the controller and gains that ran, the base scenario, or fit more parameters",
    )


def whiteness_check(white: Whiteness) -> Check:
    share = white.predictable_share
    return Check(
        "whiteness",
        share,
        MAX_PREDICTABLE_SHARE,
        share <= MAX_PREDICTABLE_SHARE,
        f"whiteness: {share:.1%} of the residual is predictable from its past {white.lags} "
        f"samples (at most {MAX_PREDICTABLE_SHARE:.0%}; Ljung-Box Q {white.ljung_box_q:.4g}): "
        "the model misses part of the response; check the controller and gains that ran "
        "and the base scenario, fit more parameters, or look at --plot",
    )


def validation_check(validation_rms_rad: float, fit_rms_rad: float, samples: int) -> Check:
    # a noiseless log replayed exactly: 0 / 0, as good as it gets
    ratio = validation_rms_rad / fit_rms_rad if fit_rms_rad > 0.0 else 1.0
    if fit_rms_rad == 0.0 and validation_rms_rad > 0.0:
        ratio = math.inf
    return Check(
        "validation",
        ratio,
        MAX_VALIDATION_RATIO,
        ratio <= MAX_VALIDATION_RATIO,
        f"validation: on the last {samples} samples, which the fit did not see, the RMS "
        f"residual is {validation_rms_rad:.3g} rad, {ratio:.3g} x the fitted part's (at "
        f"most {MAX_VALIDATION_RATIO}): the fitted values do not predict the rest of the "
        "log; check the controller, gains and base scenario, or record a longer log",
    )


def failed(checks: tuple[Check, ...]) -> list[str]:
    """The lines of the checks that failed, in order."""
    return [c.line for c in checks if not c.passed]


def refusal(lines: list[str], hints: list[str] | None = None) -> GateError:
    """The error of a refused fit: a heading, one line per failed check, then the hints."""
    heading = f"fit refused ({len(lines)} check{'s' if len(lines) > 1 else ''} failed; "
    text = heading + "--force writes it anyway):\n  " + "\n  ".join(lines)
    return GateError(text + "".join(f"\n{hint}" for hint in hints or []))


def head(log: RobotLog, samples: int) -> RobotLog:
    """The log's first `samples`: the part a fit sees."""
    return RobotLog(
        log.path, log.time_s[:samples], log.position_rad[:samples], log.reference_rad[:samples]
    )


def _rms(x: np.ndarray) -> float:
    return math.sqrt(float(np.mean(x**2)))


@dataclass(frozen=True, kw_only=True)
class Assessment:
    """A fitted plant's replay of the whole log: its figures and the gate's checks."""

    residual_rad: np.ndarray  # (N,) simulated - recorded
    fit_samples: int  # the first ones, fitted; the rest held out
    rms_residual_rad: float  # over the whole log
    r_squared: float  # of the tracking error, over the whole log
    validation_rms_residual_rad: float
    whiteness: Whiteness  # of the fitted part's residual
    checks: tuple[Check, ...]


def assess(simulated_rad: np.ndarray, log: RobotLog, fit_samples: int) -> Assessment:
    """The checks of a plant fitted to the log's first `fit_samples`, replayed over all
    of it; FitError if the replay diverges (no figure to force it by)."""
    if not np.all(np.isfinite(simulated_rad)):
        raise FitError(
            "fit: the fitted plant diverges on the log; check the controller and gains "
            "that ran and the base scenario"
        )
    residual = simulated_rad - log.position_rad
    rms = _rms(residual)
    # R^2 of the tracking error q - r, not of q: a closed loop that tracks well makes q
    # follow r whatever the plant, so only the error says how much of it the model explains
    r_squared = r_squared_of(float(residual @ residual), log.position_rad - log.reference_rad)
    fitted_part, held_out = residual[:fit_samples], residual[fit_samples:]
    white = whiteness(fitted_part)
    validation_rms = _rms(held_out)
    checks = (
        r_squared_check(r_squared, rms),
        whiteness_check(white),
        validation_check(validation_rms, _rms(fitted_part), held_out.size),
    )
    return Assessment(
        residual_rad=residual,
        fit_samples=fit_samples,
        rms_residual_rad=rms,
        r_squared=r_squared,
        validation_rms_residual_rad=validation_rms,
        whiteness=white,
        checks=checks,
    )


def calibration_record(
    log: RobotLog,
    fitted: dict[str, FittedValue],
    assessed: Assessment,
    interval_bandwidth_samples: int,
    forced: list[str],
) -> Calibration:
    """The calibrated scenario's record of the fit, its checks, and what was forced."""
    white = assessed.whiteness
    return Calibration(
        log=log.path,
        samples=log.samples,
        rms_residual_rad=assessed.rms_residual_rad,
        r_squared=assessed.r_squared,
        fitted=fitted,
        fit_samples=assessed.fit_samples,
        whiteness_lags=white.lags,
        ljung_box_q=white.ljung_box_q,
        ljung_box_p=white.ljung_box_p,
        interval_bandwidth_samples=interval_bandwidth_samples,
        checks={
            c.name: FitCheck(figure=c.figure, threshold=c.threshold, passed=c.passed)
            for c in assessed.checks
        },
        forced=forced,
    )
