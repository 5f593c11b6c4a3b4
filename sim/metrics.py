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
"""

from __future__ import annotations

from dataclasses import dataclass

import numba as nb
import numpy as np

STEP_KEYS = ("rise_time_s", "overshoot_pct", "settling_time_s")
ERROR_KEYS = ("steady_state_error_deg", "max_steady_error_deg", "rms_error_deg")
METRIC_KEYS = (*STEP_KEYS, *ERROR_KEYS, "chattering_nm", "saturated_fraction")


@dataclass(frozen=True)
class MetricsOptions:
    rise_limits: tuple[float, float] = (0.0, 0.9)
    settling_band: float = 0.01
    steady_fraction: float = 0.25
    steady_after_s: float | None = None


@nb.njit(cache=True, parallel=True, nogil=True)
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
    for b in nb.prange(error.shape[0]):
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


def _steady_window(t: np.ndarray, start: int, end: int, options: MetricsOptions) -> tuple[int, int]:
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
    holds = edges or [(0, t.size, np.nan, np.nan)]
    edge_table = np.array(holds, dtype=float)
    windows = np.array([_steady_window(t, a, b, options) for a, b, _, _ in holds], dtype=np.int64)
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
    return {
        "rise_time_s": out[:, :, 0].mean(axis=1),
        "overshoot_pct": out[:, :, 1].mean(axis=1),
        "settling_time_s": out[:, :, 2].mean(axis=1),
        "steady_state_error_deg": np.degrees(out[:, :, 3].mean(axis=1)),
        "max_steady_error_deg": np.degrees(out[:, :, 4].max(axis=1)),
        "rms_error_deg": np.degrees(rms),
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
