"""How sensitive a gain set is to each of its gains: J and the largest steady-state
error with each tuned gain scaled by each of `SENSITIVITY_FACTORS`."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from gaintune.tuner.probe import Probe

SENSITIVITY_FACTORS = (0.5, 0.8, 1.25, 2.0)


def finite(value: float) -> float | None:
    return float(value) if math.isfinite(value) else None


def sensitivity(
    probe: Probe, tuned: Sequence[str] | None = None
) -> dict[str, dict[str, dict[str, float | None] | None]]:
    """J and the largest steady-state error with each tuned gain scaled by each factor
    (the paper's claim 3, that DOSMC is insensitive to its parameters), in one batch. A
    scaled gain outside the controller's bounds is not simulated (None)."""
    spec, row = probe.controller, probe.gains[0]
    names = [g.name for g in spec.gains if g.tune] if tuned is None else list(tuned)
    cases: list[tuple[str, str, np.ndarray]] = []
    for i, gain in enumerate(spec.gains):
        if gain.name not in names:
            continue
        for factor in SENSITIVITY_FACTORS:
            scaled = row.copy()
            scaled[i] = row[i] * factor
            if gain.allows(scaled[i]):
                cases.append((gain.name, f"x{factor:g}", scaled))
    table: dict[str, dict[str, dict[str, float | None] | None]] = {
        g.name: {f"x{factor:g}": None for factor in SENSITIVITY_FACTORS}
        for g in spec.gains
        if g.name in names
    }
    if not cases:
        return table
    result = probe.run(probe.scenario, np.array([case[2] for case in cases]))
    errors = result.metrics["max_steady_error_deg"]
    for sample, (name, factor_key, _) in enumerate(cases):
        table[name][factor_key] = {
            "objective": float(result.objective[sample]),
            "max_steady_error_deg": finite(float(errors[sample])),
        }
    return table
