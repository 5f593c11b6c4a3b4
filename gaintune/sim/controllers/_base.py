"""What a controller declares: its gains (the default search space), the rows of its
parameter and state blocks, and its compiled `init`, `step` and `tick`.

The step acts on lane b of chunk c (see `sim.lanes`) and is the same for the joint
kernel and the full-arm runner:

    tau = step(p, s, w, c, b, shared, shared_by_lanes, t_s, h_s, x: Sensed, m: Nominal)

`p` is the parameter block (rows `params.at`, filled from `prepare(gains, h_s)` by name),
`s` the state block (rows `state.at`), `w` the controller's buffer block (rows of its own,
e.g. DOSMC's window), `x` what the controller senses and `m` the nominal model it may
use. `shared = tick(p, c, k, t_s)` is computed once per chunk and control step: a tuple
whose first item says whether its other items hold for every lane of the chunk (DOSMC:
the window slot, and gamma and zeta1 where the lanes share their parameters); the step
gets that first item again as `shared_by_lanes`, a constant in each of the two copies
of the lane loop the control stage compiles, so a copy keeps only the path it takes.
The step returns the saturated torque it applied and has already fed that torque to its
observer. `init(p, s, w, c, b, y0_rad)` sets the lane's state before the first step.

A run may start with the controller already running (`sim.scenario.InitialState`, for a
log of a running robot): then `warm(p, s, w, c, b, x: Sensed, m: Nominal, command_nm)`
runs after `init` and sets the states a log cannot show (an integrator, an observer's
disturbance estimate) so that the controller gives `command_nm` at the sensed first
sample. `m.tau_model_nm` is 0 there: a controller whose state cannot be set that way
declares no `warm`, and a running start is refused for it.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import KW_ONLY, dataclass
from typing import Any, Literal, NamedTuple

import numba as nb
import numpy as np

from gaintune.sim.errors import InputError
from gaintune.sim.lanes import Layout


class Sensed(NamedTuple):
    """What one lane's controller reads at one control step."""

    y_rad: float  # measured position
    v_rad_s: float  # measured velocity
    r_rad: float  # reference position, velocity, acceleration
    rd_rad_s: float
    rdd_rad_s2: float


class Nominal(NamedTuple):
    """The controller's knowledge of the plant at one control step."""

    inertia_kgm2: float  # nominal D, mismatch applied
    tau_model_nm: float  # nominal C0 q' + G0 at the measured state
    ff_coulomb_nm: float  # friction feedforward coefficients, eq. (27)
    ff_viscous_nm_s: float
    tau_max_nm: float


@nb.njit(nogil=True, inline="always")
def no_tick(p: np.ndarray, c: int, k: int, t: float) -> tuple[bool]:
    """Nothing shared by a chunk's lanes."""
    return (False,)


@nb.njit(nogil=True, inline="always")
def cannot_warm(
    p: np.ndarray, s: np.ndarray, w: np.ndarray, c: int, b: int, x: Sensed, m: Nominal, u: float
) -> None:
    """Bound where a controller has no `warm`: never called (`check_initial_state`)."""


def no_buffer(params: Mapping[str, np.ndarray]) -> int:
    return 0


@dataclass(frozen=True)
class Gain:
    """One tunable gain: bounds, scale, default and unit. `tune=False` fixes it by default."""

    name: str
    low: float
    high: float
    default: float
    unit: str
    _: KW_ONLY  # the rest by name: a table of gains reads as what each value is
    scale: Literal["linear", "log"] = "linear"
    tune: bool = True
    doc: str = ""
    # 0 is allowed besides [low, high]: the term switched off (a log-scale search never
    # reaches it; a study fixes it, `search_space: {ros2_pid: {i: {fixed: 0}}}`)
    zero: bool = False

    def allows(self, value: Any) -> Any:
        """Whether `value` (or each of an array) is a value this gain may take."""
        within = (value >= self.low) & (value <= self.high)
        return within | (value == 0.0) if self.zero else within

    @property
    def bounds_text(self) -> str:
        return f"[{self.low:g}, {self.high:g}]" + (" or 0" if self.zero else "")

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
    params: Layout
    state: Layout
    _: KW_ONLY  # the functions and flags by name
    prepare: Callable[[Mapping[str, np.ndarray], float], dict[str, np.ndarray]]
    init: Any  # numba dispatcher (p, s, w, c, b, y0) -> None
    step: Any  # numba dispatcher, signature in the module docstring
    uses_observer_velocity: bool
    # numba dispatcher (p, s, w, c, b, x, m, command_nm) -> None: the states of a
    # controller already running (module docstring); None: it can only start at rest
    warm: Any = None
    uses_model: bool = False  # needs C0 q' + G0 (the arm runner computes it only then)
    buffer_rows: Callable[[Mapping[str, np.ndarray]], int] = no_buffer
    tick: Any = no_tick  # numba dispatcher (p, c, k, t) -> (shared_by_lanes, ...)
    chunk_uniform: str | None = None  # a parameter that must not vary within a chunk
    # parameters whose agreement across a chunk's lanes `tick` reads, from the params
    # row `lanes_share` (1 where they agree), filled per chunk by `sim.blocks`
    lanes_share: tuple[str, ...] = ()
    # the law is control_toolbox's PID statement by statement, so the gains are
    # ros2_control parameters with their meaning intact: the only ones it exports
    control_toolbox: bool = False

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
            bad = ~g.allows(column)
            if np.any(bad):
                value = float(column[np.argmax(bad)])
                raise GainError(
                    f"{self.name}.{g.name}: {value:g} is outside its bounds {g.bounds_text}"
                )

    def columns(self, matrix: np.ndarray) -> dict[str, np.ndarray]:
        return {g.name: matrix[:, j] for j, g in enumerate(self.gains)}
