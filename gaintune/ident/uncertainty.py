"""How far a fit's residual is from white noise, and intervals that do not assume it is.

An output-error fit's residual is the sensor's noise plus whatever the model misses. The
second part is coloured (it follows the response), and so is the noise of a filtered
sensor; the textbook covariance s^2 (J^T J)^-1 assumes neither, and its intervals are
then too narrow: the issue behind this module measured 0 of 4 parameters inside theirs.

The intervals here are Newey-West's (1987) heteroskedasticity and autocorrelation
consistent (HAC) sandwich on the fit's own Jacobian,

    cov = (J^T J)^-1 S (J^T J)^-1,   S = sum over |l| <= L of w_l sum_t g_t g_{t-l}^T,

with g_t = J_t e_t the score of sample t, Bartlett weights w_l = 1 - |l| / (L + 1) (the
sum stays positive semi-definite) and the bandwidth L from Andrews' (1991) AR(1) plug-in
rule, so that a residual correlated over many samples gets a long window and a white one
a short window. Chosen over a block bootstrap: the Jacobian is already there when
the fit ends, while a bootstrap refits the closed loop once per resample (hundreds of
simulated fits, minutes per log). For white residuals it gives the textbook intervals,
up to a factor of order L / N.

The whiteness figures: the residual's autocorrelation up to `LAGS`, Ljung-Box's Q on
it (Ljung & Box 1978) with its p-value, and the predictable share, the fraction of the
residual's variance that its own past `LAGS` samples predict (the one-step error of an
AR(`LAGS`) fit by the Yule-Walker equations). White noise: a share of about LAGS / N; a
residual that is mostly model error: near 1. Q's p-value says whether there is any
colour at all, and for thousands of samples there nearly always is some; the share says
how much of the residual it is, which is what the acceptance gate (`ident.gate`) needs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.linalg import solve_toeplitz
from scipy.stats import chi2

LAGS = 20  # 20 ms at 1 kHz: longer than the noise's correlation, shorter than a response
Z95 = 1.959963984540054


@dataclass(frozen=True)
class Whiteness:
    """The residual's whiteness: its autocorrelation and what it adds up to."""

    lags: int
    autocorrelation: np.ndarray  # (lags,) rho_1 .. rho_lags
    ljung_box_q: float
    ljung_box_p: float  # of Q under white residuals (chi^2 with `lags` degrees of freedom)
    predictable_share: float  # of the residual's variance, by its past `lags` samples


def autocorrelation(residual: np.ndarray, lags: int) -> np.ndarray:
    """rho_1 .. rho_lags of the residual about its mean (the biased estimator, whose
    Toeplitz matrix is positive definite)."""
    e = residual - residual.mean()
    power = float(e @ e)
    if power == 0.0:
        return np.zeros(lags)
    return np.array([float(e[k:] @ e[: e.size - k]) / power for k in range(1, lags + 1)])


def whiteness(residual: np.ndarray, lags: int = LAGS) -> Whiteness:
    """The whiteness figures of `residual` (at least `lags` + 2 samples)."""
    n = residual.size
    rho = autocorrelation(residual, lags)
    q = float(n * (n + 2) * np.sum(rho**2 / (n - np.arange(1, lags + 1))))
    # Yule-Walker: the AR(lags) coefficients a solve R a = rho, and the one-step error's
    # variance is (1 - rho . a) of the residual's
    toeplitz = np.concatenate([[1.0], rho[:-1]])
    ar = solve_toeplitz(toeplitz, rho)
    share = float(np.clip(rho @ ar, 0.0, 1.0))
    return Whiteness(lags, rho, q, float(chi2.sf(q, lags)), share)


def bandwidth(scores: np.ndarray) -> int:
    """Andrews' (1991) AR(1) plug-in bandwidth for the Bartlett kernel, from each score
    column's lag-1 autocorrelation; at most a quarter of the samples."""
    n = scores.shape[0]
    g = scores - scores.mean(axis=0)
    num = den = 0.0
    for column in g.T:
        power = float(column @ column)
        if power == 0.0:
            continue
        rho = min(float(column[1:] @ column[:-1]) / power, 0.99)
        variance = power / n
        num += 4.0 * rho**2 * variance**2 / ((1.0 - rho) ** 6 * (1.0 + rho) ** 2)
        den += variance**2 / (1.0 - rho) ** 4
    alpha = num / den if den > 0.0 else 0.0
    return int(min(math.floor(1.1447 * (alpha * n) ** (1.0 / 3.0)), n // 4))


def hac_covariance(jacobian: np.ndarray, residual: np.ndarray) -> tuple[np.ndarray, int]:
    """(Newey-West's covariance of the parameters, its bandwidth L in samples) for a
    least-squares fit with Jacobian (N, k) and residual (N,) at the optimum."""
    return hac_covariance_of_scores(jacobian * residual[:, None], jacobian.T @ jacobian)


def hac_covariance_of_scores(scores: np.ndarray, normal: np.ndarray) -> tuple[np.ndarray, int]:
    """Newey-West's sandwich from the scores g_t (N, k), one row per instant (several
    equations at one instant, as the joints of an arm, add their scores into one row),
    and the normal matrix J^T J (k, k); with its bandwidth L in samples."""
    n, k = scores.shape
    lag_window = bandwidth(scores)
    s = scores.T @ scores
    for lag in range(1, lag_window + 1):
        weight = 1.0 - lag / (lag_window + 1.0)
        cross = scores[lag:].T @ scores[:-lag]
        s += weight * (cross + cross.T)
    bread = np.linalg.inv(normal)
    # n / (n - k): the small-sample correction of s^2's n - k, as the textbook formula has
    return bread @ s @ bread * (n / max(n - k, 1)), lag_window
