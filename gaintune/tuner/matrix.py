"""Scenario matrices: `vary:` on a scenario expands it over scenario fields.

    vary:
      inertia_mismatch: [0.5, 1.0, 2.0]     # values of a field (dotted for nested ones)
      payload.mass_kg: [0.0, 2.0]            # 0 kg: no payload
      friction.coulomb_nm: {low: 1.0, high: 4.0}   # a range: needs sample
      sample: 8      # optional: 8 random draws instead of the cartesian product
      seed: 3        # optional: the draws' seed (default: the study's), for a held-out draw

The product has one scenario per combination, in the order the fields are written, the
last field varying fastest; a draw takes each field uniformly from its list or range, with
numpy's generator seeded by (seed, the scenario's position in the study): the study
file's seed, not a seed given on the command line or in a job request for the optimiser.
Each expanded scenario is named `base[field=value,...]`.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping
from typing import Annotated, Any

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

from gaintune.sim.scenario import Scenario, ScenarioError, scenario_from_mapping

Number = Annotated[float, Field(allow_inf_nan=False)]


class Range(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)
    low: Number
    high: Number

    @model_validator(mode="after")
    def _ordered(self) -> Range:
        if self.high < self.low:
            raise ValueError("high must be at least low")
        return self


class Vary(BaseModel):
    """The fields a scenario varies over, and how (product or `sample` draws)."""

    model_config = ConfigDict(extra="allow", frozen=True)
    sample: Annotated[int, Field(ge=1, le=10_000)] | None = None
    seed: Annotated[int, Field(ge=0)] | None = None

    @property
    def fields(self) -> dict[str, list[Any] | Range]:
        out: dict[str, list[Any] | Range] = {}
        for name, value in (self.model_extra or {}).items():
            if isinstance(value, Mapping):
                out[name] = Range.model_validate(value)
            elif isinstance(value, list) and value:
                out[name] = list(value)
            else:
                raise ValueError(
                    f"{name}: expected a list of values or a {{low, high}} range, got {value!r}"
                )
        return out

    @model_validator(mode="after")
    def _check(self) -> Vary:
        fields = self.fields
        if not fields:
            raise ValueError("name at least one scenario field to vary")
        ranges = [name for name, v in fields.items() if isinstance(v, Range)]
        if ranges and self.sample is None:
            raise ValueError(f"{ranges[0]}: a range needs sample: N (the product needs lists)")
        return self


MAX_MATRIX = 4096  # scenarios of one entry's matrix, and of a request's in all


def matrix_size(vary: Mapping[str, Any]) -> int:
    """The scenarios a `vary:` mapping (as written, not yet validated) expands to:
    `sample`, else the product of its lists' lengths, in Python ints (an int64 product
    of 64 two-value fields wraps to 0)."""
    sample = vary.get("sample")
    if isinstance(sample, int) and not isinstance(sample, bool):
        return sample
    return math.prod(
        len(v) for k, v in vary.items() if k not in ("sample", "seed") and isinstance(v, list)
    )


def set_path(data: dict[str, Any], path: str, value: Any) -> dict[str, Any]:
    """A copy of `data` with the dotted `path` set; a missing or null parent becomes a
    mapping (so `payload.mass_kg` adds a payload with its other fields' defaults), and
    `payload.mass_kg: 0` removes the payload."""
    head, _, rest = path.partition(".")
    out = dict(data)
    if not rest:
        out[head] = value
        return out
    if head == "payload" and rest == "mass_kg" and value == 0:
        out["payload"] = None
        return out
    parent = out.get(head)
    out[head] = set_path(dict(parent) if isinstance(parent, Mapping) else {}, rest, value)
    return out


def _label(value: Any) -> str:
    return f"{value:.6g}" if isinstance(value, float) else str(value)


def combinations(vary: Vary, seed: int, position: int) -> list[dict[str, Any]]:
    """Each expanded scenario's field values, in order."""
    fields = vary.fields
    if vary.sample is None:
        lists = [v for v in fields.values() if isinstance(v, list)]
        count = math.prod(len(v) for v in lists)  # Python ints: no wrap
        if count > MAX_MATRIX:
            raise ValueError(f"the product has {count} scenarios, above {MAX_MATRIX}")
        return [dict(zip(fields, combo, strict=True)) for combo in itertools.product(*lists)]
    rng = np.random.default_rng([vary.seed if vary.seed is not None else seed, position])
    draws = []
    for _ in range(vary.sample):
        draw: dict[str, Any] = {}
        for name, values in fields.items():
            if isinstance(values, Range):
                draw[name] = float(rng.uniform(values.low, values.high))
            else:
                draw[name] = values[int(rng.integers(len(values)))]
        draws.append(draw)
    return draws


def expand(
    data: Mapping[str, Any], vary: Vary, seed: int, position: int, source: str
) -> list[Scenario]:
    """The scenarios of one `vary:` entry, validated; errors name the field and value."""
    base = dict(data)
    name = str(base.get("name", "scenario"))
    try:
        combos = combinations(vary, seed, position)
    except ValueError as e:
        raise ScenarioError(f"{source}: vary: {e}") from None
    out = []
    for combo in combos:
        changed = base
        for path, value in combo.items():
            changed = set_path(changed, path, value)
        changed["name"] = f"{name}[{','.join(f'{k}={_label(v)}' for k, v in combo.items())}]"
        where = f"{source}: vary ({', '.join(f'{k}={_label(v)}' for k, v in combo.items())})"
        out.append(scenario_from_mapping(changed, where))
    return out


def cvar(values: np.ndarray, fraction: float) -> np.ndarray:
    """Mean of the worst `fraction` (at least one) of each row's values (n, S) -> (n,)."""
    count = max(1, int(np.ceil(fraction * values.shape[1] - 1e-9)))
    worst = -np.sort(-values, axis=1)[:, :count]
    return worst.mean(axis=1)
