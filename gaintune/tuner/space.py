"""Search spaces: a controller's gain declarations, narrowed or fixed per study.

Optimisers see the unit box [0, 1]^d of the tuned gains; `to_gains` maps it onto the full
gain matrix the simulator takes (log-scale gains map geometrically, fixed gains are
filled in), and `to_unit` is its inverse.

A per-joint space (`joints` given: arm mode, every moving joint its own gains) has one
dimension per joint and tuned gain, named `joint.gain`, and maps onto (n, J, n_gains);
an override keyed `joint.gain` applies to that joint only, one keyed `gain` to all.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Annotated, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

from gaintune.sim.controllers import ControllerSpec, Gain, GainError

Finite = Annotated[float, Field(allow_inf_nan=False)]


class GainOverride(BaseModel):
    """A study's change to one gain: fix it, or tune it over narrower (or other) bounds."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    fixed: Finite | None = None
    low: Finite | None = None
    high: Finite | None = None
    scale: Literal["linear", "log"] | None = None
    tune: bool | None = None

    @model_validator(mode="after")
    def _consistent(self) -> GainOverride:
        if self.fixed is not None and any(v is not None for v in (self.low, self.high, self.scale)):
            raise ValueError("give either fixed or low/high/scale, not both")
        if self.low is not None and self.high is not None and self.low >= self.high:
            raise ValueError(f"low ({self.low:g}) must be below high ({self.high:g})")
        return self


@dataclass(frozen=True)
class Dimension:
    """One tuned gain and where it sits in the controller's gain order."""

    gain: Gain
    column: int
    joint: int = 0  # in a per-joint space, the joint's index in `SearchSpace.joints`

    def to_value(self, unit: np.ndarray) -> np.ndarray:
        u = np.clip(unit, 0.0, 1.0)
        lo, hi = self.gain.low, self.gain.high
        if self.gain.scale == "log":
            # exp(log(1e5)) is 100000.00000000001: the corners of the box would land just
            # outside the gain's bounds (and be refused) without the clip
            return np.clip(np.exp(np.log(lo) + u * (np.log(hi) - np.log(lo))), lo, hi)
        return lo + u * (hi - lo)

    def to_unit(self, value: np.ndarray) -> np.ndarray:
        lo, hi = self.gain.low, self.gain.high
        if self.gain.scale == "log":
            return (np.log(value) - np.log(lo)) / (np.log(hi) - np.log(lo))
        return (value - lo) / (hi - lo)


@dataclass(frozen=True)
class SearchSpace:
    controller: ControllerSpec
    dimensions: tuple[Dimension, ...]
    base: np.ndarray  # (n_gains,) defaults with fixed values applied; per joint (J, n_gains)
    joints: tuple[str, ...] = ()  # a per-joint space: the moving joints, in the arm's order

    @property
    def dims(self) -> int:
        return len(self.dimensions)

    @property
    def names(self) -> list[str]:
        if self.joints:
            return [f"{self.joints[d.joint]}.{d.gain.name}" for d in self.dimensions]
        return [d.gain.name for d in self.dimensions]

    def to_gains(self, unit: np.ndarray) -> np.ndarray:
        """(n, d) unit points -> (n, n_gains) gain matrix in the controller's order, or
        (n, J, n_gains) in a per-joint space."""
        unit = np.atleast_2d(np.asarray(unit, dtype=float))
        if unit.shape[1] != self.dims:
            raise ValueError(f"expected points of {self.dims} dimensions, got {unit.shape[1]}")
        gains = np.repeat(self.base[None, ...], unit.shape[0], axis=0)
        for j, dim in enumerate(self.dimensions):
            if self.joints:
                gains[:, dim.joint, dim.column] = dim.to_value(unit[:, j])
            else:
                gains[:, dim.column] = dim.to_value(unit[:, j])
        return gains

    def to_unit(self, gains: np.ndarray) -> np.ndarray:
        """The inverse of `to_gains` (the tuned entries only)."""
        gains = np.asarray(gains, dtype=float)
        if self.joints:
            gains = gains.reshape(-1, len(self.joints), gains.shape[-1])
            return np.column_stack(
                [d.to_unit(gains[:, d.joint, d.column]) for d in self.dimensions]
            )
        gains = np.atleast_2d(gains)
        return np.column_stack([d.to_unit(gains[:, d.column]) for d in self.dimensions])

    def gains_dict(self, gains_row: np.ndarray) -> dict[str, float]:
        """One gain set by name; in a per-joint space the first joint's (see
        `joint_gains_dict`)."""
        row = gains_row[0] if self.joints else gains_row
        return {g.name: float(v) for g, v in zip(self.controller.gains, row, strict=True)}

    def joint_gains_dict(self, gains_row: np.ndarray) -> dict[str, dict[str, float]]:
        """Per joint, by name: a per-joint space's (J, n_gains) row."""
        return {
            joint: {g.name: float(v) for g, v in zip(self.controller.gains, row, strict=True)}
            for joint, row in zip(self.joints, gains_row, strict=True)
        }


def search_space(
    spec: ControllerSpec,
    overrides: Mapping[str, GainOverride] | None = None,
    joints: tuple[str, ...] = (),
) -> SearchSpace:
    """The controller's declared space with a study's overrides applied; with `joints`,
    one gain set per joint (overrides keyed `joint.gain` for one joint)."""
    overrides = dict(overrides or {})
    valid = set(spec.gain_names) | {f"{j}.{g}" for j in joints for g in spec.gain_names}
    unknown = sorted(set(overrides) - valid)
    if unknown:
        raise GainError(
            f"search_space.{spec.name}: unknown gain(s) {', '.join(unknown)}; "
            f"gains: {', '.join(spec.gain_names)}"
            + (f", or joint.gain for the joints {', '.join(joints)}" if joints else "")
        )
    if not joints:
        base, dimensions = _gain_dimensions(spec, overrides, "", 0)
        return SearchSpace(spec, tuple(dimensions), base)
    bases, every = [], []
    for j, joint in enumerate(joints):
        base, dimensions = _gain_dimensions(spec, overrides, joint, j)
        bases.append(base)
        every.extend(dimensions)
    return SearchSpace(spec, tuple(every), np.stack(bases), joints)


def _gain_dimensions(
    spec: ControllerSpec, overrides: Mapping[str, GainOverride], joint: str, index: int
) -> tuple[np.ndarray, list[Dimension]]:
    """One gain set's defaults with fixed values, and its tuned dimensions."""
    base = np.array([g.default for g in spec.gains])
    dimensions = []
    prefix = f"{joint}." if joint else ""
    for column, gain in enumerate(spec.gains):
        change = overrides.get(f"{prefix}{gain.name}", overrides.get(gain.name, GainOverride()))
        where = f"search_space.{spec.name}.{prefix}{gain.name}"
        if change.fixed is not None:
            _check_within(gain, change.fixed, where)
            base[column] = change.fixed
            continue
        low = gain.low if change.low is None else change.low
        high = gain.high if change.high is None else change.high
        _check_within(gain, low, f"{where}.low")
        _check_within(gain, high, f"{where}.high")
        if low >= high:
            raise GainError(f"{where}: low ({low:g}) must be below high ({high:g})")
        scale = change.scale or gain.scale
        if scale == "log" and low <= 0.0:
            raise GainError(f"{where}: a log-scale range needs low > 0")
        tune = gain.tune if change.tune is None else change.tune
        if change.low is not None or change.high is not None or change.scale is not None:
            tune = change.tune if change.tune is not None else True
        if not tune:
            continue
        default = min(max(gain.default, low), high)
        narrowed = Gain(gain.name, low, high, default, gain.unit, scale=scale, doc=gain.doc)
        dimensions.append(Dimension(narrowed, column, index))
    if not dimensions:
        raise GainError(
            f"search_space.{spec.name}: every gain{' of ' + joint if joint else ''} is fixed; "
            "nothing to tune"
        )
    return base, dimensions


def _check_within(gain: Gain, value: float, where: str) -> None:
    if not gain.allows(value):
        raise GainError(f"{where}: {value:g} is outside the gain's bounds {gain.bounds_text}")
