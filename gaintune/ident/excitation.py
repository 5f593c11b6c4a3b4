"""Excitation plans: a reference for the robot's own controller to follow while its
response is recorded, inside the joint's limits.

A chirp (a logarithmic sweep, scipy.signal.chirp), a multisine (log-spaced lines with
Schroeder's phases, which keep the crest factor low) or random steps (hold times from
1/f_high to 1/f_low, each edge a ramp), each faded in and out by a Tukey window so the
joint starts and ends at rest at home. The amplitude is first bounded by the limits the signal alone
must respect (angle, and speed for the sines: A 2 pi f_high), then the closed loop is
simulated with the scenario's controller and gains and the amplitude shrunk until the
simulated angle, speed and torque stay inside the URDF's (or the scenario's) limits.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
from scipy.signal import chirp
from scipy.signal.windows import tukey

from gaintune.sim.errors import InputError
from gaintune.sim.robot import JointLimits, home_angle, joint_limits
from gaintune.sim.runner import SimResult, simulate
from gaintune.sim.scenario import Scenario, TableReference

Kind = Literal["chirp", "multisine", "steps"]
KINDS: tuple[Kind, ...] = ("chirp", "multisine", "steps")
MULTISINE_LINES = 24
FADE_FRACTION = 0.1  # of the plan, split between its start and its end
LIMIT_MARGIN = 0.9  # of each limit that the simulated plan may use
SHRINK = 0.9  # at least this factor on the amplitude after a plan left a limit
MAX_SHRINKS = 20


class ExcitationError(InputError):
    """No plan fits: bad band or duration, or the limits leave no room to move."""


@dataclass(frozen=True, kw_only=True)
class Plan:
    """A reference plan on the control grid: absolute joint angles."""

    time_s: np.ndarray
    reference_rad: np.ndarray  # absolute (home + excitation)
    home_rad: float
    amplitude_rad: float  # after any shrinking
    requested_amplitude_rad: float
    peak_position_rad: tuple[float, float]  # simulated min, max (absolute)
    peak_velocity_rad_s: float
    peak_torque_nm: float
    limits: JointLimits


def shape(kind: Kind, t: np.ndarray, band_hz: tuple[float, float], seed: int) -> np.ndarray:
    """The unit-peak excitation of a kind on the time grid, faded in and out."""
    f_low, f_high = band_hz
    duration = float(t[-1]) if t.size > 1 else 1.0
    if kind == "chirp":
        x = chirp(t, f0=f_low, t1=duration, f1=f_high, method="logarithmic", phi=-90.0)
    elif kind == "multisine":
        lines = np.geomspace(f_low, f_high, MULTISINE_LINES)
        k = np.arange(1, MULTISINE_LINES + 1)
        phases = -np.pi * k * (k - 1) / MULTISINE_LINES  # Schroeder (1970)
        x = np.sin(2.0 * np.pi * lines[:, None] * t[None, :] + phases[:, None]).sum(axis=0)
    else:
        x = _random_steps(t, band_hz, seed)
    x = x * tukey(t.size, FADE_FRACTION)
    peak = float(np.max(np.abs(x)))
    return x / peak if peak > 0.0 else x


def _random_steps(t: np.ndarray, band_hz: tuple[float, float], seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    f_low, f_high = band_hz
    x = np.zeros(t.size)
    start = 0
    h = float(t[1] - t[0])
    while start < t.size:
        hold = round(rng.uniform(1.0 / f_high, 1.0 / f_low) / h)
        x[start : start + max(hold, 1)] = rng.uniform(-1.0, 1.0)
        start += max(hold, 1)
    # each edge a ramp of a fifth of the shortest hold: a sharp edge's reference speed
    # (and a PID's derivative kick) would saturate the drive at any amplitude
    width = max(1, round(1.0 / (5.0 * f_high * h)))
    return np.convolve(np.pad(x, (width - 1, 0), mode="edge"), np.ones(width) / width, "valid")


def _signal_bound(
    kind: Kind, limits: JointLimits, home: float, band_hz: tuple[float, float]
) -> float:
    """The largest amplitude the signal itself allows: the angle limits around home and,
    for the sines, the speed limit at the band's top."""
    room = min(home - limits.lower_rad, limits.upper_rad - home) * LIMIT_MARGIN
    if room <= 0.0:
        raise ExcitationError(
            f"home: {home:.4g} rad leaves no room inside the joint's limits "
            f"[{limits.lower_rad:.4g}, {limits.upper_rad:.4g}] rad"
        )
    if kind != "steps" and math.isfinite(limits.velocity_rad_s) and limits.velocity_rad_s > 0:
        room = min(room, LIMIT_MARGIN * limits.velocity_rad_s / (2.0 * math.pi * band_hz[1]))
    return room


def plan_scenario(base: Scenario, relative_rad: np.ndarray) -> Scenario:
    """The scenario that runs a plan: the base with the plan as its reference, no
    artificial disturbance (the plan runs on the real robot)."""
    return base.replace(
        reference=TableReference(position_rad=[float(x) for x in relative_rad]).model_dump(),
        external_disturbance=None,
    )


def _peaks(result: SimResult, home: float) -> tuple[float, float, float, float]:
    position = result.position_rad[0]
    velocity = np.gradient(position, result.scenario.step_s)
    torque = result.torque_nm[0] if result.torque_nm is not None else np.zeros(1)
    return (
        float(position.min()),
        float(position.max()),
        float(np.abs(velocity).max()),
        float(np.abs(torque).max()),
    )


def _overshoot(peaks: tuple[float, float, float, float], limits: JointLimits, home: float) -> float:
    """How far the simulated plan goes past the allowed share of its worst limit: <= 1
    inside. The response is close to linear in the amplitude, so dividing it by this
    ratio lands near the limit."""
    low, high, speed, torque = peaks
    room = min(home - limits.lower_rad, limits.upper_rad - home) * LIMIT_MARGIN
    excursion = max(home - low, high - home)
    return max(
        excursion / room,
        speed / (LIMIT_MARGIN * limits.velocity_rad_s),
        torque / (LIMIT_MARGIN * limits.torque_nm),
    )


def make_plan(
    base: Scenario,
    kind: Kind,
    *,
    amplitude_rad: float,
    band_hz: tuple[float, float],
    duration_s: float,
    controller: str,
    gains: dict[str, float],
    seed: int = 0,
) -> Plan:
    """A plan of `kind` for the base scenario's joint, checked by simulating it."""
    if base.mode != "joint":
        raise ExcitationError("mode: excitation plans are for one joint (mode: joint)")
    f_low, f_high = band_hz
    if not 0.0 < f_low < f_high:
        raise ExcitationError("--band-hz: give LOW HIGH with 0 < LOW < HIGH")
    if f_high > 0.25 * base.control_rate_hz:
        raise ExcitationError(
            f"--band-hz: {f_high:g} Hz is above a quarter of the {base.control_rate_hz:g} Hz "
            "control rate"
        )
    if duration_s * f_low < 2.0:
        raise ExcitationError(
            f"--duration-s: {duration_s:g} s holds fewer than two periods of {f_low:g} Hz"
        )
    if amplitude_rad <= 0.0:
        raise ExcitationError("--amplitude-rad: must be positive")
    scenario = base.replace(duration_s=duration_s)
    home = home_angle(scenario.robot, scenario.home, scenario.joint)
    limits = joint_limits(scenario.robot, scenario.joint, scenario.torque_limit_nm)
    t = np.arange(scenario.n_steps) * scenario.step_s
    unit = shape(kind, t, band_hz, seed)
    amplitude = min(amplitude_rad, _signal_bound(kind, limits, home, band_hz))
    for _ in range(MAX_SHRINKS):
        run = simulate(plan_scenario(scenario, amplitude * unit), controller, gains, record=True)
        peaks = _peaks(run, home)
        over = _overshoot(peaks, limits, home) if run.success[0] else math.inf
        if over <= 1.0:
            return Plan(
                time_s=t,
                reference_rad=home + amplitude * unit,
                home_rad=home,
                amplitude_rad=amplitude,
                requested_amplitude_rad=amplitude_rad,
                peak_position_rad=(peaks[0], peaks[1]),
                peak_velocity_rad_s=peaks[2],
                peak_torque_nm=peaks[3],
                limits=limits,
            )
        amplitude *= min(SHRINK, 0.95 / over)
    raise ExcitationError(
        f"{controller}: with these gains the joint leaves its limits (angle "
        f"[{limits.lower_rad:.3g}, {limits.upper_rad:.3g}] rad, speed "
        f"{limits.velocity_rad_s:.3g} rad/s, torque {limits.torque_nm:.3g} Nm) even at "
        f"{amplitude:.3g} rad; lower --band-hz or check the gains"
    )


def write_plan(plan: Plan, path: str) -> None:
    """CSV: t_s, r_rad (absolute joint angle), one row per control period."""
    table = np.column_stack([plan.time_s, plan.reference_rad])
    np.savetxt(path, table, delimiter=",", header="t_s,r_rad", comments="", fmt="%.9g")
