"""Where the replay of a log starts: at rest, or running as the robot was.

A log cut from a running robot starts moving, or holding a pose with the controller's
integrator carrying the load: a replay from rest (integrator, observer and delay ring at
zero) cannot follow it, and the fit either refuses it or bends the plant to it. Started
running (`sim.scenario.InitialState`), the replay starts at the log's first angle and
velocity with the command the controller was applying then: the controller's hidden
states (the PID's integral, the ESO's disturbance estimate) are those that give it, the
delay ring holds it and the actuator delivers it. The three are nuisance parameters,
fitted with the plant's (`initial_command`, `initial_angle`, `initial_velocity`), kept in
the fit's record and not in the calibrated plant; with the two-mass drive so are the two
components of its ringing then (`initial_ringing`, `initial_ringing_quadrature`): it
rings for seconds after a change of command, a log cut within them starts with it, and
a link that friction holds creeps under it (`sim.physics`), which a replay without it
would put down to the plant (a hold cut 1.5 s after the step that set it: inertia -9 %).

The angle and velocity are fitted, not read off the log: a log that starts at a kink
(a release, the first instant of a disturbance) has no velocity that a few samples
give, and the noise of one sample would be the velocity's error over one period. They
start from a quadratic fitted by least squares to the log's first `START_WINDOW_S` (at
least `START_SAMPLES` samples).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Literal

import numpy as np

from gaintune.ident.log import RobotLog
from gaintune.ident.parameters import Parameter
from gaintune.sim.actuators import actuator
from gaintune.sim.scenario import InitialState, Scenario

Start = Literal["rest", "running"]
STARTS: tuple[Start, ...] = ("rest", "running")  # `identify --start`
INITIAL_COMMAND = "initial_command"
RUNNING_HINT = (
    "if the log starts with the robot already moving or holding a load, "
    "replay it as it started: --start running"
)
START_WINDOW_S = 0.02
START_SAMPLES = 5
# how far the fitted first angle and velocity may be from the log's estimate
ANGLE_SPAN_RAD = 0.01
VELOCITY_SPAN_RAD_S = 1.0


def log_start(log: RobotLog, step_s: float) -> tuple[float, float]:
    """(angle rad, velocity rad/s) at the log's first sample, from a quadratic fitted to
    its first samples."""
    n = min(log.samples, max(START_SAMPLES, round(START_WINDOW_S / step_s) + 1))
    t = np.arange(n) * step_s
    _, slope, value = np.polyfit(t, log.position_rad[:n], 2)
    return float(value), float(slope)


def running_start(scenario: Scenario, log: RobotLog, home_rad: float) -> Scenario:
    """The replay's scenario started running at the log's first angle and velocity, the
    command (to be fitted) first taken as zero."""
    angle_rad, velocity_rad_s = log_start(log, scenario.step_s)
    return scenario.replace(
        initial_state={
            "angle_rad": angle_rad - home_rad,
            "velocity_rad_s": velocity_rad_s,
            "command_nm": 0.0,
        }
    )


def _initial(scenario: Scenario) -> InitialState:
    assert scenario.initial_state is not None, "the replay starts running"
    return scenario.initial_state


def _setter(field: str) -> Callable[[Scenario, float], Scenario]:
    def apply(scenario: Scenario, value: float) -> Scenario:
        initial = _initial(scenario).model_copy(update={field: value})
        return scenario.model_copy(update={"initial_state": initial})

    return apply


def _getter(field: str) -> Callable[[Scenario], float]:
    def read(scenario: Scenario) -> float:
        return float(getattr(_initial(scenario), field))

    return read


def initial_state_parameters(started: Scenario, command_limit_nm: float) -> list[Parameter]:
    """The nuisance parameters of a running start (`running_start`'s scenario): the
    first angle and velocity within `ANGLE_SPAN_RAD` and `VELOCITY_SPAN_RAD_S` of the
    log's, and the command within the controller's command limit. Every start begins at
    the log's values (and a zero command): they are nearly given, and random ones would
    start the replay far from the log."""
    initial = _initial(started)
    angle, velocity = initial.angle_rad or 0.0, initial.velocity_rad_s
    # within the command limit: a full reversal rings by up to twice it, but bounds of
    # twice it sent the fit of a hold (tests/test_identify_running.py) to a minimum with
    # the inertia 8.8 % low, where these find it within 0.41 %: the ringing's two
    # components are a rough valley to search
    ring = command_limit_nm
    spans = (  # name, unit, the InitialState field, bounds
        (INITIAL_COMMAND, "Nm", "command_nm", -command_limit_nm, command_limit_nm),
        ("initial_ringing", "Nm", "ringing_nm", -ring, ring),
        ("initial_ringing_quadrature", "Nm", "ringing_quadrature_nm", -ring, ring),
        ("initial_angle", "rad", "angle_rad", angle - ANGLE_SPAN_RAD, angle + ANGLE_SPAN_RAD),
        (
            "initial_velocity",
            "rad/s",
            "velocity_rad_s",
            velocity - VELOCITY_SPAN_RAD_S,
            velocity + VELOCITY_SPAN_RAD_S,
        ),
    )
    rings = actuator(started.actuator, started.step_s / started.physics_substeps).rings
    return [
        Parameter(
            name,
            unit,
            low,
            high,
            log=False,
            apply=_setter(field),
            read=_getter(field),
            random_start=False,
        )
        for name, unit, field, low, high in spans
        if rings or not field.startswith("ringing")
    ]
