"""Waypoints with times, interpolated as ros2_controllers' joint_trajectory_controller
(JTC) samples them with `interpolation_method: splines`.

Checked against `joint_trajectory_controller/src/trajectory.cpp` of ros2_controllers
6.9.0 (commit 94e74de, `Trajectory::sample` and `interpolate_between_points`; the same
rules in jazzy 4.x and kilted 5.x):
- each segment is a polynomial between two waypoints: linear with positions only (its
  velocity the segment's slope, acceleration 0), cubic Hermite with velocities, quintic
  with velocities and accelerations;
- before the first waypoint the JTC interpolates from the state it had when the goal
  arrived (here: at rest at the first waypoint's position at t = 0, velocity and
  acceleration zero where the waypoints give them);
- a sample at a waypoint's time belongs to the segment that starts there;
- from the last waypoint's time on it holds the last waypoint: its position, and its
  velocity and acceleration (0 where not given), as the JTC does.
The polynomials are scipy's `BPoly.from_derivatives`: the unique polynomial of degree
2 m - 1 matching m derivatives at both ends of a segment, which is the JTC's.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Goal:
    """Where a trajectory ends: the control step at (or first after) the last
    waypoint's time, and the band its error must settle in (rad)."""

    step: int
    tolerance_rad: float


@dataclass(frozen=True)
class Waypoints:
    """Times (s, increasing) and per waypoint the position (rad) and, optionally, the
    velocity (rad/s) and acceleration (rad/s^2); the derivatives given for all or none."""

    time_s: np.ndarray
    position_rad: np.ndarray
    velocity_rad_s: np.ndarray | None = None
    acceleration_rad_s2: np.ndarray | None = None

    @property
    def derivatives(self) -> int:
        """How many derivatives each segment matches at its ends: 1 linear, 2 cubic,
        3 quintic."""
        if self.velocity_rad_s is None:
            return 1
        return 2 if self.acceleration_rad_s2 is None else 3

    def columns(self) -> np.ndarray:
        """(n, derivatives) position, velocity, acceleration per waypoint."""
        parts = [self.position_rad, self.velocity_rad_s, self.acceleration_rad_s2]
        return np.column_stack([np.asarray(p, float) for p in parts[: self.derivatives]])


def with_lead_in(points: Waypoints) -> Waypoints:
    """The waypoints preceded by the JTC's point before the trajectory: at rest at the
    first waypoint's position at t = 0 (nothing to add when the first is at t = 0)."""
    if points.time_s[0] <= 0.0:
        return points

    def prepend(values: np.ndarray | None, start: float) -> np.ndarray | None:
        return None if values is None else np.concatenate([[start], values])

    return Waypoints(
        np.concatenate([[0.0], points.time_s]),
        np.concatenate([[points.position_rad[0]], points.position_rad]),
        prepend(points.velocity_rad_s, 0.0),
        prepend(points.acceleration_rad_s2, 0.0),
    )


def sample_waypoints(points: Waypoints, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Position, velocity and acceleration (rad, rad/s, rad/s^2) on the instants t."""
    full = with_lead_in(points)
    columns = full.columns()
    position = np.full(t.size, columns[-1, 0])
    velocity = np.full(t.size, columns[-1, 1] if full.derivatives > 1 else 0.0)
    acceleration = np.full(t.size, columns[-1, 2] if full.derivatives > 2 else 0.0)
    moving = t < full.time_s[-1]  # from the last waypoint's time on: held (above)
    if full.time_s.size > 1 and np.any(moving):
        # imported here: scipy.interpolate (and the scipy.optimize it loads) is 0.4 s of
        # every process's start, the API's and each worker's, and only trajectories use it
        from scipy.interpolate import BPoly

        spline = BPoly.from_derivatives(full.time_s, list(columns))
        inside = t[moving]
        position[moving] = spline(inside)
        velocity[moving] = spline.derivative(1)(inside)
        # a linear segment has no second derivative: BPoly's is 0, as the JTC's
        acceleration[moving] = spline.derivative(2)(inside) if full.derivatives > 1 else 0.0
    return position, velocity, acceleration


def goal_step(t: np.ndarray, goal_time_s: float) -> int:
    """The first control step at or after the goal time (the last waypoint's)."""
    return int(np.searchsorted(t, goal_time_s - 1e-12))


def waypoints_of(
    time_s: Sequence[float],
    position_rad: Sequence[float],
    velocity_rad_s: Sequence[float] | None,
    acceleration_rad_s2: Sequence[float] | None,
) -> Waypoints:
    def array(values: Sequence[float] | None) -> np.ndarray | None:
        return None if values is None else np.asarray(values, dtype=float)

    return Waypoints(
        np.asarray(time_s, dtype=float),
        np.asarray(position_rad, dtype=float),
        array(velocity_rad_s),
        array(acceleration_rad_s2),
    )
