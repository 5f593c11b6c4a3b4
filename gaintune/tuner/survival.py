"""When a perturbed run still works, relative to the nominal run of the same gains.

A perturbed run still works when it did not diverge, spends at most `saturation_factor`
times the nominal fraction of the run at the torque limit (or the nominal plus
`saturation_slack`, whichever is larger), its torque total variation is at most
`variation_factor` times the nominal, and its largest steady-state error stays below
`max_steady_error_deg` (or `steady_error_factor` times the nominal, if larger).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from gaintune.sim.errors import InputError
from gaintune.sim.runner import SimResult


@dataclass(frozen=True)
class Survival:
    """When a perturbed run still works, relative to the nominal run of the same gains."""

    saturation_factor: float = 2.0
    saturation_slack: float = 0.02
    variation_factor: float = 3.0
    max_steady_error_deg: float = 1.0
    steady_error_factor: float = 2.0

    def __post_init__(self) -> None:
        for name, value in asdict(self).items():
            if not math.isfinite(value) or value < 0.0:
                raise InputError(f"survival.{name}: must be a finite number >= 0, got {value}")


@dataclass(frozen=True)
class Nominal:
    """The figures a perturbed run is held to, per gain set (B,)."""

    saturated_fraction: np.ndarray
    chattering_nm: np.ndarray
    max_steady_error_deg: np.ndarray
    success: np.ndarray

    @classmethod
    def of(cls, result: SimResult) -> Nominal:
        m = result.metrics
        return cls(
            m["saturated_fraction"], m["chattering_nm"], m["max_steady_error_deg"], result.success
        )


def shortfall(result: SimResult, nominal: Nominal, survival: Survival) -> np.ndarray:
    """How far each run (B,) is from still working: 0 where it works, else the sum of the
    relative excess over each allowance, plus 10 (and up to 10 more the earlier it
    failed) for a run that diverged. A nominal run that failed has nothing to hold to:
    every perturbed run of it falls short by 20."""
    m = result.metrics
    allowed_saturation = np.maximum(
        survival.saturation_factor * nominal.saturated_fraction,
        nominal.saturated_fraction + survival.saturation_slack,
    )
    allowed_variation = survival.variation_factor * nominal.chattering_nm + 1e-9
    allowed_error = np.maximum(
        survival.max_steady_error_deg, survival.steady_error_factor * nominal.max_steady_error_deg
    )

    def excess(value: np.ndarray, allowed: np.ndarray) -> np.ndarray:
        ratio = np.nan_to_num(value, nan=0.0) / np.maximum(allowed, 1e-12)
        return np.maximum(ratio - 1.0, 0.0)

    gap = (
        excess(m["saturated_fraction"], allowed_saturation)
        + excess(m["chattering_nm"], allowed_variation)
        + excess(m["max_steady_error_deg"], allowed_error)
    )
    early = 1.0 - np.clip(result.fail_time_s / result.scenario.duration_s, 0.0, 1.0)
    gap = np.where(result.success, gap, 10.0 + 10.0 * early)
    return np.where(nominal.success, np.nan_to_num(gap, nan=20.0, posinf=20.0), 20.0)


DEFAULT_SURVIVAL = Survival()  # the probes' and margins' default allowances
