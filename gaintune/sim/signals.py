"""Time signals of a scenario: references, the external disturbance d1 and sensor noise.

All are sampled once on the control (or physics) grid and shared by every sample of a
batch: particles of one swarm see the same disturbance and the same noise, so their
scores differ only by their gains (common random numbers).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from gaintune.sim.trajectory import Goal, goal_step, sample_waypoints, waypoints_of


@dataclass(frozen=True)
class Reference:
    """Desired position, velocity and acceleration relative to home (rad, rad/s, rad/s^2)."""

    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    edges: list[tuple[int, int, float, float]]  # (first step, end step, level before, after)
    goal: Goal | None = None  # a trajectory's: where the path ends (the tracking metrics)


def step_reference(t: np.ndarray, amplitude: float, start_s: float, offset: float) -> Reference:
    position = np.where(t >= start_s - 1e-12, offset + amplitude, offset)
    return _piecewise_constant(position, offset)


def square_reference(
    t: np.ndarray, amplitude: float, period_s: float, start_s: float, offset: float
) -> Reference:
    """Square wave between offset and offset + amplitude, rising at start_s."""
    phase = np.mod(t - start_s + 1e-12, period_s)
    high = (t >= start_s - 1e-12) & (phase < period_s / 2.0)
    return _piecewise_constant(np.where(high, offset + amplitude, offset), offset)


def sine_reference(
    t: np.ndarray, amplitude: float, period_s: float, start_s: float, offset: float
) -> Reference:
    w = 2.0 * np.pi / period_s
    tau = np.maximum(t - start_s, 0.0)
    on = t >= start_s
    position = offset + np.where(on, amplitude * np.sin(w * tau), 0.0)
    velocity = np.where(on, amplitude * w * np.cos(w * tau), 0.0)
    acceleration = np.where(on, -amplitude * w * w * np.sin(w * tau), 0.0)
    return Reference(position, velocity, acceleration, [])


def _piecewise_constant(position: np.ndarray, initial_level: float) -> Reference:
    """Derivatives are zero away from edges; the edges are listed for the step metrics."""
    previous = np.concatenate([[initial_level], position[:-1]])
    starts = np.flatnonzero(position != previous)
    ends = np.concatenate([starts[1:], [position.size]])[: starts.size]
    edges = [
        (int(a), int(b), float(previous[a]), float(position[a]))
        for a, b in zip(starts, ends, strict=True)
    ]
    zeros = np.zeros_like(position)
    return Reference(position, zeros, zeros.copy(), edges)


class ReferenceParameters(Protocol):
    """A scenario's `reference` block; the kind says which other fields it has."""

    @property
    def kind(self) -> str: ...
    @property
    def offset_rad(self) -> float: ...


def table_reference(samples: Sequence[float], t: np.ndarray) -> Reference:
    """Samples on the control grid, the last held; derivatives by central differences."""
    position = np.full(t.size, float(samples[-1]))
    n = min(len(samples), t.size)
    position[:n] = np.asarray(samples[:n], dtype=float)
    h = float(t[1] - t[0]) if t.size > 1 else 1.0
    velocity = np.gradient(position, h) if t.size > 1 else np.zeros(1)
    acceleration = np.gradient(velocity, h) if t.size > 1 else np.zeros(1)
    return Reference(position, velocity, acceleration, [])


def trajectory_reference(spec: ReferenceParameters, t: np.ndarray) -> Reference:
    """A `TrajectoryReference`'s waypoints interpolated as the JTC does (`sim.trajectory`)."""
    column = getattr(spec, "column")  # noqa: B009
    points = waypoints_of(
        column("time_s"),
        column("position_rad"),
        column("velocity_rad_s"),
        column("acceleration_rad_s2"),
    )
    position, velocity, acceleration = sample_waypoints(points, t)
    tolerance_rad = float(getattr(spec, "goal_tolerance_rad"))  # noqa: B009
    goal = Goal(goal_step(t, float(points.time_s[-1])), tolerance_rad)
    return Reference(position, velocity, acceleration, [], goal)


def reference_signal(spec: ReferenceParameters, t: np.ndarray) -> Reference:
    """The reference a scenario's `reference` block describes, on the time grid t."""
    if spec.kind == "table":
        return table_reference(getattr(spec, "position_rad"), t)  # noqa: B009
    if spec.kind == "trajectory":
        return trajectory_reference(spec, t)
    amplitude = float(getattr(spec, "amplitude_rad"))  # noqa: B009
    start_s = float(getattr(spec, "start_s"))  # noqa: B009
    if spec.kind == "step":
        return step_reference(t, amplitude, start_s, spec.offset_rad)
    period_s = float(getattr(spec, "period_s"))  # noqa: B009 square and sine have one
    if spec.kind == "square":
        return square_reference(t, amplitude, period_s, start_s, spec.offset_rad)
    return sine_reference(t, amplitude, period_s, start_s, spec.offset_rad)


def triangle_wave(t: np.ndarray, frequency_hz: float) -> np.ndarray:
    """Unit triangle wave, 0 at t = 0, peak 1 at a quarter period, -1 at three quarters."""
    phase = np.mod(t * frequency_hz + 0.25, 1.0)
    return 1.0 - 4.0 * np.abs(phase - 0.5)


def external_disturbance(
    t: np.ndarray,
    *,
    sine_nm: float,
    triangle_nm: float,
    offset_nm: float,
    t0_s: float,
    t1_s: float,
    sine_hz: float = 4.0,
    triangle_hz: float = 0.25,
) -> np.ndarray:
    """d1 of eq. (28): A0 sin(8 pi (t - t0)) + A1 tri(t - t1) + A2 for t >= t0, else 0."""
    d = (
        sine_nm * np.sin(2.0 * np.pi * sine_hz * (t - t0_s))
        + triangle_nm * triangle_wave(t - t1_s, triangle_hz)
        + offset_nm
    )
    return np.where(t >= t0_s, d, 0.0)


def noise_sigma(reference: np.ndarray, snr_db: float | None) -> float:
    """Noise standard deviation for an SNR relative to the reference signal's power."""
    if snr_db is None:
        return 0.0
    power = float(np.mean(reference**2))
    return float(np.sqrt(power / 10.0 ** (snr_db / 10.0)))


def band_limited_noise(rng: np.random.Generator, n_steps: int, sigma: float) -> np.ndarray:
    """White noise held over each control period (band-limited to the Nyquist rate)."""
    if sigma == 0.0:
        return np.zeros(n_steps)
    return rng.normal(0.0, sigma, n_steps)


def measurement_noise(
    seed: int,
    position_snr_db: float | None,
    velocity_snr_db: float | None,
    references: list[np.ndarray],
    n_steps: int,
) -> tuple[np.ndarray, np.ndarray]:
    """Position and velocity noise (J, N) for J joints' references, from one seeded
    Generator: all position sequences first, then all velocity sequences."""
    rng = np.random.default_rng(seed)
    noise_q = np.stack(
        [band_limited_noise(rng, n_steps, noise_sigma(r, position_snr_db)) for r in references]
    )
    noise_v = np.stack(
        [band_limited_noise(rng, n_steps, noise_sigma(r, velocity_snr_db)) for r in references]
    )
    return noise_q, noise_v
