"""What a controller declares: its gains (the default search space) and its step function.

A step function is compiled (numba) and acts on one sample and one joint:

    tau = step(params, state, t_s, h_s, y_rad, v_meas_rad_s, r_rad, rd_rad_s, rdd_rad_s2,
               inertia0_kgm2, tau_model_nm, ff_coulomb_nm, ff_viscous_nm_s, tau_max_nm)

`params` is one row of `prepare(gains, h_s)`, `state` one row of the controller's state
(initialised by `init(params, state, y_rad)`). `inertia0` is the nominal D (mismatch
applied), `tau_model` the nominal C0 q' + G0 at the measured state; the step returns the
saturated torque it applied and has already fed that torque to its observer. The same
step serves the single-joint kernel and the full-arm runner.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from sim.errors import InputError


@dataclass(frozen=True)
class Gain:
    """One tunable gain: bounds, scale, default and unit. `tune=False` fixes it by default."""

    name: str
    low: float
    high: float
    default: float
    unit: str
    scale: Literal["linear", "log"] = "linear"
    tune: bool = True
    doc: str = ""

    def __post_init__(self) -> None:
        if not self.low <= self.default <= self.high:
            raise ValueError(f"gain {self.name}: default outside [{self.low}, {self.high}]")
        if self.scale == "log" and self.low <= 0.0:
            raise ValueError(f"gain {self.name}: a log-scale gain needs a positive lower bound")


class GainError(InputError):
    """Gains of the wrong name, shape, value or outside their declared bounds."""


@dataclass(frozen=True)
class ControllerSpec:
    name: str
    title: str
    gains: tuple[Gain, ...]
    prepare: Callable[[Mapping[str, np.ndarray], float], np.ndarray]
    state_size: Callable[[np.ndarray], int]
    init: Any  # numba dispatcher (params, state, y0) -> None
    step: Any  # numba dispatcher, signature in the module docstring
    uses_observer_velocity: bool
    uses_model: bool = False  # needs C0 q' + G0 (the arm runner computes it only then)

    @property
    def gain_names(self) -> list[str]:
        return [g.name for g in self.gains]

    def defaults(self) -> dict[str, float]:
        return {g.name: g.default for g in self.gains}

    def gain(self, name: str) -> Gain:
        for g in self.gains:
            if g.name == name:
                return g
        raise GainError(f"{self.name}: unknown gain {name!r}; gains: {', '.join(self.gain_names)}")

    def gain_matrix(self, gains: Mapping[str, Any] | np.ndarray | None) -> np.ndarray:
        """(B, n_gains) from a matrix, or from a mapping of scalars or (B,) arrays.

        Names missing from a mapping take their defaults. Every value must be finite and
        within the gain's declared bounds.
        """
        if gains is None:
            gains = {}
        if isinstance(gains, Mapping):
            unknown = sorted(set(gains) - set(self.gain_names))
            if unknown:
                raise GainError(
                    f"{self.name}: unknown gain(s) {', '.join(unknown)}; "
                    f"gains: {', '.join(self.gain_names)}"
                )
            columns = [
                np.atleast_1d(np.asarray(gains.get(g.name, g.default), float)) for g in self.gains
            ]
            batch = max(c.size for c in columns)
            if any(c.size not in (1, batch) for c in columns):
                raise GainError(f"{self.name}: gain arrays must share one batch size")
            matrix = np.stack([np.broadcast_to(c, (batch,)) for c in columns], axis=1)
        else:
            matrix = np.atleast_2d(np.asarray(gains, dtype=float))
            if matrix.ndim != 2 or matrix.shape[1] != len(self.gains):
                raise GainError(
                    f"{self.name}: gains must have shape (B, {len(self.gains)}) "
                    f"in the order {', '.join(self.gain_names)}"
                )
        self.check_bounds(matrix)
        return np.ascontiguousarray(matrix, dtype=float)

    def check_bounds(self, matrix: np.ndarray) -> None:
        for j, g in enumerate(self.gains):
            column = matrix[:, j]
            if not np.all(np.isfinite(column)):
                raise GainError(f"{self.name}.{g.name}: gain must be a finite number")
            bad = (column < g.low) | (column > g.high)
            if np.any(bad):
                value = float(column[np.argmax(bad)])
                raise GainError(
                    f"{self.name}.{g.name}: {value:g} is outside its bounds [{g.low:g}, {g.high:g}]"
                )

    def columns(self, matrix: np.ndarray) -> dict[str, np.ndarray]:
        return {g.name: matrix[:, j] for j, g in enumerate(self.gains)}
