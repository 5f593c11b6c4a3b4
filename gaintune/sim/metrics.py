"""Step and tracking metrics of the paper's Table 1, batched over samples.

Per step edge (a step, or each edge of a square wave), with x the response normalised
so that the level before the edge is 0 and the commanded level is 1:
- rise time: first time x >= high minus first time x >= low (default 0-90 %),
- overshoot: max(x) - 1 in % of the step (0 if it never passes the target),
- settling time: the first sample after the last one with |x - 1| >= band (NaN if the
  response is still outside the band at the end of the hold),
- steady-state error: mean |e| over the steady window (last quarter of the hold, or from
  `steady_after_s`), and the max |e| there.
These are python-control's `step_info(..., RiseTimeLimits=(0, 0.9),
SettlingTimeThreshold=0.01)` definitions, taken against the commanded level.

The closed loops compute them on the fly (`track`, `close_hold`): the holds and their
steady windows are known from the reference before the run, so each lane keeps running
accumulators for the hold it is in and writes the hold's metrics at its last step; no
(B, N) array is needed. They read the error rounded to float32, as a recorded trajectory
stores it, so that `tracking_metrics` of a recording gives the same figures to the bit.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numba as nb
import numpy as np

from gaintune.sim.compiling import register_kernel
from gaintune.sim.controllers._laws import jit_inline
from gaintune.sim.lanes import LANES, Layout

STEP_KEYS = ("rise_time_s", "overshoot_pct", "settling_time_s")
ERROR_KEYS = ("steady_state_error_deg", "max_steady_error_deg", "rms_error_deg")
METRIC_KEYS = (*STEP_KEYS, *ERROR_KEYS, "chattering_nm", "saturated_fraction")


@dataclass(frozen=True)
class MetricsOptions:
    rise_limits: tuple[float, float] = (0.0, 0.9)
    settling_band: float = 0.01
    steady_fraction: float = 0.25
    steady_after_s: float | None = None


# serial: a parallel kernel's parfor passes cost more compile time than this offline
# check of recorded trajectories ever runs (`sim.parallel`)
@nb.njit(cache=True, nogil=True)
def _edge_metrics(
    t: np.ndarray,
    reference: np.ndarray,
    error: np.ndarray,
    edges: np.ndarray,
    windows: np.ndarray,
    with_steps: bool,
    lo: float,
    hi: float,
    band: float,
    out: np.ndarray,
    rms: np.ndarray,
) -> None:
    """out[b, e] = (rise, overshoot, settling, mean |e| and max |e| in the steady window)."""
    nan = np.nan
    for b in range(error.shape[0]):
        sum_sq = 0.0
        for k in range(error.shape[1]):
            sum_sq += float(error[b, k]) ** 2
        rms[b] = np.sqrt(sum_sq / error.shape[1])
        for e in range(edges.shape[0]):
            start, end = int(edges[e, 0]), int(edges[e, 1])
            before, after = edges[e, 2], edges[e, 3]
            rise = overshoot = settling = nan
            if with_steps:
                i_lo = i_hi = last_out = -1
                x_max = -np.inf
                finite = True
                for k in range(start, end):
                    x = (reference[k] - error[b, k] - before) / (after - before)
                    if not np.isfinite(x):
                        finite = False
                        break
                    if i_lo < 0 and x >= lo:
                        i_lo = k
                    if i_hi < 0 and x >= hi:
                        i_hi = k
                    x_max = max(x_max, x)
                    if abs(x - 1.0) >= band:
                        last_out = k
                if finite:
                    if i_hi >= 0:
                        rise = t[i_hi] - t[i_lo]
                    overshoot = max(x_max - 1.0, 0.0) * 100.0
                    settled = last_out + 1 if last_out >= 0 else start
                    if settled < end:
                        settling = t[settled] - t[start]
            total = 0.0
            worst = 0.0
            for k in range(windows[e, 0], windows[e, 1]):
                magnitude = abs(float(error[b, k]))
                total += magnitude
                worst = max(worst, magnitude)
            count = windows[e, 1] - windows[e, 0]
            out[b, e, 0] = rise
            out[b, e, 1] = overshoot
            out[b, e, 2] = settling
            out[b, e, 3] = total / count
            out[b, e, 4] = worst


register_kernel(_edge_metrics, "step-metrics", "metrics")


def holds_of(
    edges: list[tuple[int, int, float, float]], n_steps: int
) -> list[tuple[int, int, float, float]]:
    """The step edges, or one hold over the whole run without them (a sine)."""
    return edges or [(0, n_steps, np.nan, np.nan)]


def steady_window(t: np.ndarray, start: int, end: int, options: MetricsOptions) -> tuple[int, int]:
    if options.steady_after_s is not None:
        first = max(start, int(np.searchsorted(t, options.steady_after_s - 1e-12)))
        if first < end:
            return first, end
    length = max(1, round((end - start) * options.steady_fraction))
    return end - length, end


def tracking_metrics(
    t: np.ndarray,
    reference: np.ndarray,
    error: np.ndarray,
    edges: list[tuple[int, int, float, float]],
    options: MetricsOptions = MetricsOptions(),
) -> dict[str, np.ndarray]:
    """All step and error metrics of responses with error (B, N) = reference - y.

    Step metrics are averaged over the edges (NaN without edges, e.g. a sine); the
    steady-state error is averaged over the holds and the max steady error is the worst.
    One compiled pass over the batch.
    """
    error = np.atleast_2d(error)
    if error.dtype not in (np.float32, np.float64):
        error = error.astype(float)
    holds = holds_of(edges, t.size)
    edge_table = np.array(holds, dtype=float)
    windows = np.array([steady_window(t, a, b, options) for a, b, _, _ in holds], dtype=np.int64)
    out = np.empty((error.shape[0], len(holds), 5))
    rms = np.empty(error.shape[0])
    lo, hi = options.rise_limits
    _edge_metrics(
        np.asarray(t, float),
        np.asarray(reference, float),
        np.ascontiguousarray(error),
        edge_table,
        windows,
        bool(edges),
        lo,
        hi,
        options.settling_band,
        out,
        rms,
    )
    return summarise_holds(out, rms)


def summarise_holds(out: np.ndarray, rms_rad: np.ndarray) -> dict[str, np.ndarray]:
    """Metrics per sample from per-hold figures out (B, holds, 5) and the RMS error."""
    return {
        "rise_time_s": out[:, :, 0].mean(axis=1),
        "overshoot_pct": out[:, :, 1].mean(axis=1),
        "settling_time_s": out[:, :, 2].mean(axis=1),
        "steady_state_error_deg": np.degrees(out[:, :, 3].mean(axis=1)),
        "max_steady_error_deg": np.degrees(out[:, :, 4].max(axis=1)),
        "rms_error_deg": np.degrees(rms_rad),
    }


def step_edge_metrics(
    t: np.ndarray,
    y: np.ndarray,
    level_before: float,
    level_after: float,
    options: MetricsOptions = MetricsOptions(),
) -> dict[str, np.ndarray]:
    """Rise, overshoot and settling of responses y (B, n) to one edge at t[0]."""
    y = np.atleast_2d(np.asarray(y, dtype=float))
    reference = np.full(t.size, float(level_after))
    metrics = tracking_metrics(
        t, reference, reference - y, [(0, t.size, level_before, level_after)], options
    )
    return {key: metrics[key] for key in STEP_KEYS}


def edges_of_recording(reference: np.ndarray, y: np.ndarray) -> list[tuple[int, int, float, float]]:
    """Step edges of a recorded reference; none if it is not piecewise constant (a sine).

    A recording that starts on the edge (reference already at the target, the response
    elsewhere) has an edge at sample 0 from the response's first value.
    """
    jumps = np.flatnonzero(np.abs(np.diff(reference)) > 1e-12) + 1
    if jumps.size > max(1, reference.size // 20):
        return []
    starts = [int(i) for i in jumps]
    levels = [float(reference[i - 1]) for i in jumps]
    if abs(reference[0] - y[0]) > 1e-9 * max(1.0, abs(reference[0])):
        starts.insert(0, 0)
        levels.insert(0, float(y[0]))
    ends = [*starts[1:], reference.size]
    return [
        (a, b, before, float(reference[a]))
        for a, b, before in zip(starts, ends, levels, strict=True)
    ]


def metrics_of_recording(
    t: np.ndarray, reference: np.ndarray, y: np.ndarray, options: MetricsOptions = MetricsOptions()
) -> dict[str, float]:
    """Metrics of one recorded response (columns t, ref, y; e.g. a log of a real joint)."""
    edges = edges_of_recording(reference, y)
    values = tracking_metrics(t, reference, reference - y, edges, options)
    return {key: float(value[0]) for key, value in values.items()}


# -- on the fly, inside the closed loops -----------------------------------------------------

# Per lane: the hold being run (first samples at or above the rise limits, highest
# normalised response, last sample outside the settling band, all finite so far, sum and
# max of |e| in its steady window) and the whole run (sum of e^2, torque variation, the
# previous torque, control steps at the torque limit).
ACCUMULATORS = Layout(
    "metric accumulators",
    [
        "i_low",
        "i_high",
        "x_max",
        "last_out",
        "finite",
        "steady_sum",
        "steady_max",
        "sum_sq",
        "variation",
        "tau_prev",
        "saturated",
    ],
)
A = ACCUMULATORS.at
HOLD_FIGURES = 5  # rise, overshoot, settling, mean and max |e| in the steady window


class Holds(NamedTuple):
    """The holds of every moving joint's reference and their steady windows, (J, ...)."""

    of_step: np.ndarray  # (J, N) index of the hold step k is in, -1 outside every hold
    windowed: np.ndarray  # (J, N) 1 where step k is in its hold's steady window
    closing: np.ndarray  # (J, N) 1 at the last step of a hold
    start: np.ndarray  # (J, E) first step of each hold
    end: np.ndarray  # (J, E) end step (exclusive)
    before: np.ndarray  # (J, E) reference level before the edge
    after: np.ndarray  # (J, E) commanded level
    window_steps: np.ndarray  # (J, E) length of the steady window
    with_steps: np.ndarray  # (J,) 1 where the reference has edges (step metrics exist)
    time_s: np.ndarray  # (N,)


class Limits(NamedTuple):
    rise_low: float
    rise_high: float
    settling_band: float


def hold_plan(
    t: np.ndarray,
    edges_per_joint: list[list[tuple[int, int, float, float]]],
    options: MetricsOptions,
) -> Holds:
    """The holds of J references on the time grid t, padded to the most holds of any."""
    joints, n = len(edges_per_joint), t.size
    all_holds = [holds_of(edges, n) for edges in edges_per_joint]
    most = max(len(holds) for holds in all_holds)
    of_step = np.full((joints, n), -1, dtype=np.int64)
    windowed = np.zeros((joints, n), dtype=np.int64)
    closing = np.zeros((joints, n), dtype=np.int64)
    table = np.zeros((4, joints, most))
    window_steps = np.ones((joints, most), dtype=np.int64)
    for j, holds in enumerate(all_holds):
        for e, (start, end, before, after) in enumerate(holds):
            of_step[j, start:end] = e
            closing[j, end - 1] = 1
            first, last = steady_window(t, start, end, options)
            windowed[j, first:last] = 1
            window_steps[j, e] = last - first
            table[:, j, e] = start, end, before, after
    return Holds(
        of_step=of_step,
        windowed=windowed,
        closing=closing,
        start=table[0].astype(np.int64),
        end=table[1].astype(np.int64),
        before=table[2],
        after=table[3],
        window_steps=window_steps,
        with_steps=np.array([int(bool(edges)) for edges in edges_per_joint], dtype=np.int64),
        time_s=np.asarray(t, dtype=float),
    )


@jit_inline
def open_hold(acc: np.ndarray, c: int, b: int) -> None:
    acc[c, A.i_low + b] = -1.0
    acc[c, A.i_high + b] = -1.0
    acc[c, A.x_max + b] = -np.inf
    acc[c, A.last_out + b] = -1.0
    acc[c, A.finite + b] = 1.0
    acc[c, A.steady_sum + b] = 0.0
    acc[c, A.steady_max + b] = 0.0


@jit_inline
def open_run(acc: np.ndarray, c: int, b: int) -> None:
    open_hold(acc, c, b)
    acc[c, A.sum_sq + b] = 0.0
    acc[c, A.variation + b] = 0.0
    acc[c, A.tau_prev + b] = 0.0
    acc[c, A.saturated + b] = 0.0


@jit_inline
def track(
    acc: np.ndarray,
    c: int,
    b: int,
    k: int,
    error: float,
    x: float,
    stepping: bool,
    windowed: bool,
    limits: Limits,
) -> None:
    """Fold step k's error (and normalised response x, when in a hold with an edge) in.

    Every row is stored a value computed from it, never stored under a condition: LLVM
    drops a store of the value just loaded, and a lane loop's conditional stores are
    masked moves (AVX2's slow `vmaskmovpd`). Step indices (whole numbers, exact) move
    by 0 or the difference; maxima take `np.fmax` with a value that cannot win."""
    acc[c, A.sum_sq + b] += error * error
    step_k = float(k)
    i_low, i_high = acc[c, A.i_low + b], acc[c, A.i_high + b]
    rises_low = stepping & (i_low < 0.0) & (x >= limits.rise_low)
    rises_high = stepping & (i_high < 0.0) & (x >= limits.rise_high)
    acc[c, A.i_low + b] = i_low + (step_k - i_low) * (1.0 if rises_low else 0.0)
    acc[c, A.i_high + b] = i_high + (step_k - i_high) * (1.0 if rises_high else 0.0)
    # x_max is never NaN (it starts at -inf): fmax keeps it against a NaN x, as `>` did
    acc[c, A.x_max + b] = np.fmax(acc[c, A.x_max + b], x if stepping else -np.inf)
    last_out = acc[c, A.last_out + b]
    outside = stepping & (abs(x - 1.0) >= limits.settling_band)
    acc[c, A.last_out + b] = last_out + (step_k - last_out) * (1.0 if outside else 0.0)
    finite = (acc[c, A.finite + b] > 0.0) & (np.isfinite(x) | (not stepping))
    acc[c, A.finite + b] = 1.0 if finite else 0.0
    magnitude = abs(error) if windowed else 0.0
    acc[c, A.steady_sum + b] += magnitude
    acc[c, A.steady_max + b] = np.fmax(acc[c, A.steady_max + b], magnitude)


@jit_inline
def account_torque(acc: np.ndarray, c: int, b: int, k: int, tau: float, tau_max: float) -> None:
    """Total variation of the torque command and the steps spent at its limit (as
    `track`: at k = 0 the previous torque is open_run's 0, and the product adds 0)."""
    acc[c, A.variation + b] += abs(tau - acc[c, A.tau_prev + b]) * (1.0 if k > 0 else 0.0)
    acc[c, A.tau_prev + b] = tau
    acc[c, A.saturated + b] += 1.0 if abs(tau) >= tau_max * (1.0 - 1e-12) else 0.0


@jit_inline
def close_hold(
    acc: np.ndarray, base: int, c: int, j: int, e: int, holds: Holds, lanes: int
) -> None:
    """Write hold e's figures of the first `lanes` lanes of chunk c (0: none, a step
    that closes no hold) to the 5 rows at offset base + 5 e * LANES of the same block,
    and open the next hold."""
    t = holds.time_s
    start, end = holds.start[j, e], holds.end[j, e]
    for b in range(lanes):
        rise = overshoot = settling = np.nan
        if holds.with_steps[j] and acc[c, A.finite + b] > 0.0:
            i_low, i_high = int(acc[c, A.i_low + b]), int(acc[c, A.i_high + b])
            if i_high >= 0:
                rise = t[i_high] - t[i_low]
            overshoot = max(acc[c, A.x_max + b] - 1.0, 0.0) * 100.0
            last_out = int(acc[c, A.last_out + b])
            settled = last_out + 1 if last_out >= 0 else start
            if settled < end:
                settling = t[settled] - t[start]
        row = base + e * HOLD_FIGURES * LANES + b
        acc[c, row] = rise
        acc[c, row + LANES] = overshoot
        acc[c, row + 2 * LANES] = settling
        acc[c, row + 3 * LANES] = acc[c, A.steady_sum + b] / holds.window_steps[j, e]
        acc[c, row + 4 * LANES] = acc[c, A.steady_max + b]
        open_hold(acc, c, b)
