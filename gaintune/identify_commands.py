"""`gaintune excite` and `gaintune identify`: from the robot's own logs to a calibrated
scenario (`ident`)."""

from __future__ import annotations

import time
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, cast

import typer

from gaintune.calibrated_file import absolute_paths_written, portable
from gaintune.choices import CONTROLLER_NAMES
from gaintune.console import console, err_console, user_errors
from gaintune.ident import ROBOT_CONTROLLER
from gaintune.ident.rosbag_log import (
    CONTROLLER_STATE_TOPIC,
    JOINT_STATES_TOPIC,
    MAX_GAP_PERIODS,
    BagTopics,
)
from gaintune.sim.errors import InputError
from gaintune.sim.scenario import Scenario

if TYPE_CHECKING:
    from gaintune.ident.fit import FitResult, Method
    from gaintune.ident.initial_state import Start
    from gaintune.ident.log import RobotLog, TorqueLog
    from gaintune.ident.regression import TorqueFit

ControllerOption = Annotated[
    str, typer.Option(help=f"the controller that runs on the robot: {CONTROLLER_NAMES}")
]
GainsOption = Annotated[
    Path | None,
    typer.Option(help="its gains: a gains YAML or best-gain file (default: the declared defaults)"),
]
SetOption = Annotated[
    list[str] | None,
    typer.Option("--set", help="one of its gains: name=value (repeatable; over --gains)"),
]

# where a rosbag2 log's joint is (`ident.rosbag_log`); identify and metrics take them
BagJointOption = Annotated[
    str | None,
    typer.Option(
        "--joint", help="rosbag2: the joint's name in the messages (default: the scenario's joint)"
    ),
]
ControllerStateTopicOption = Annotated[
    str | None,
    typer.Option(
        help="rosbag2: the joint trajectory controller's state topic, read for a reference "
        f"log (default: {CONTROLLER_STATE_TOPIC}, if the bag has it)"
    ),
]
JointStatesTopicOption = Annotated[
    str | None,
    typer.Option(
        help=f"rosbag2: the joint states topic, read for a torque log (default: "
        f"{JOINT_STATES_TOPIC}, if the bag has no controller state)"
    ),
]
MaxGapOption = Annotated[
    float,
    typer.Option(
        min=1.0,
        help="rosbag2: the widest gap between two stamps resampled over, in control periods",
    ),
]


def controller_gains(
    controller: str, gains: Path | None, assignments: list[str] | None, scenario: Scenario
) -> tuple[str, dict[str, float]]:
    """The gains that run on the robot: the declared defaults, a file's, and --set."""
    from gaintune.gain_files import load_gains_file, refuse_other_controller
    from gaintune.sim.controllers import get_controller, parse_assignments

    spec = get_controller(controller)
    values = spec.defaults()
    if gains is not None:
        named, given, _, _ = load_gains_file(gains, str(scenario.joint))
        refuse_other_controller(named, spec.name)
        values.update(given)
    values.update(parse_assignments(assignments or []))
    spec.gain_matrix(values)  # names and bounds, before anything runs
    return spec.name, values


def identify(
    log: Annotated[
        Path | None,
        typer.Argument(
            help="CSV log: t (s), q (rad), and r (rad) or tau (Nm); or a rosbag2 folder, "
            ".db3 or .mcap file"
        ),
    ] = None,
    *,
    scenario: Annotated[
        Path | None, typer.Option(help="the base scenario YAML of the joint")
    ] = None,
    fit: Annotated[
        str,
        typer.Option(
            help="comma-separated: coulomb, viscous, inertia_scale, payload_mass, delay, actuator"
        ),
    ] = "coulomb,viscous,inertia_scale",
    controller: ControllerOption = ROBOT_CONTROLLER,
    gains: GainsOption = None,
    set_: SetOption = None,
    out: Annotated[
        Path | None,
        typer.Option(
            help="calibrated scenario YAML to write (with --arm: a folder for "
            "calibrated.urdf, calibrated_arm.yaml and arm_fit.json)"
        ),
    ] = None,
    plot: Annotated[Path | None, typer.Option(help="PNG: recorded vs simulated")] = None,
    method: Annotated[str, typer.Option(help="least_squares or cmaes")] = "least_squares",
    starts: Annotated[
        int | None,
        typer.Option(
            min=1,
            max=50,
            help="least-squares starts (default 3; with --arm and --scenario 1: each start "
            "costs a whole-arm simulation per step of the search)",
        ),
    ] = None,
    max_delay_steps: Annotated[int, typer.Option(min=0, max=100)] = 5,
    seed: Annotated[int, typer.Option(help="seed of the random starts")] = 0,
    joint: BagJointOption = None,
    controller_state_topic: ControllerStateTopicOption = None,
    joint_states_topic: JointStatesTopicOption = None,
    max_gap_periods: MaxGapOption = MAX_GAP_PERIODS,
    force: Annotated[
        bool,
        typer.Option(
            "--force",
            help="write a fit that fails the acceptance checks; the file lists what failed",
        ),
    ] = False,
    start: Annotated[
        str,
        typer.Option(
            help="rest: the replay starts the robot at rest, its controller freshly "
            "started; running: as the log starts (its first angle and velocity, and the "
            "command then applied, fitted as initial_command), for a log cut from a "
            "running robot"
        ),
    ] = "rest",
    arm: Annotated[
        Path | None,
        typer.Option(
            help="whole-arm identification: a torque log of every joint (CSV: t, "
            "<joint>.q, <joint>.effort; or a rosbag2 recording of joint states) with "
            "--robot URDF; or, with --scenario ARM_SCENARIO, a reference log (CSV: t, "
            "<joint>.q, <joint>.r; or the trajectory controller's state) replayed in arm mode"
        ),
    ] = None,
    robot: Annotated[Path | None, typer.Option(help="with --arm: the arm's URDF")] = None,
) -> None:
    """Fit the plant's parameters to a log of the robot.

    A log of the reference `r`: the reference drives the base scenario with the
    controller and gains that ran on the robot, and the simulated angle is fitted to the
    recorded one, on the log's first three quarters; the fit is accepted by the residual's
    whiteness and by its prediction of the last quarter (docs: identification). A log of
    the applied torque `tau`: the joint's inverse dynamics are fitted to it (no
    controller involved). A rosbag2 recording gives the reference and the measured angle
    from the trajectory controller's state, else the angle and the effort from the joint
    states, resampled onto the control period. Nothing is written when the log is
    unusable or the fit fails a check (exit code 2; a failed check is written anyway
    with --force).

    With --arm LOG --robot URDF: the whole arm at once from a torque log of every joint
    (base inertial parameters and each joint's friction, docs: identification); --out
    names a folder for the calibrated URDF and the fit's report. With --arm LOG
    --scenario ARM_SCENARIO instead: a reference log of every joint replayed in arm mode
    with the controller and gains that ran (each joint's friction and the inertia scale,
    output error, the checks above per joint)."""
    from gaintune.ident.initial_state import STARTS
    from gaintune.ident.log import read_log
    from gaintune.ident.searches import METHODS
    from gaintune.sim.robot import joint_name
    from gaintune.sim.scenario import load_scenario

    if arm is not None:
        from gaintune.arm_commands import identify_arm_command

        with user_errors():
            if log is not None:
                raise InputError("--arm LOG takes the log; give no LOG argument")
            if scenario is None:
                identify_arm_command(arm, robot, out, joint_states_topic, max_gap_periods)
                return
            _identify_arm_reference(
                arm,
                scenario,
                (controller, gains, set_),
                [n.strip() for n in fit.split(",") if n.strip()],
                robot=robot,
                out=out,
                plot=plot,
                starts=starts or 1,
                seed=seed,
                force=force,
                bag=(controller_state_topic, max_gap_periods),
            )
        return
    with user_errors():
        if log is None or scenario is None:
            raise InputError("identify: give the LOG and --scenario (or --arm LOG --robot URDF)")
        if method not in METHODS:
            raise InputError(f"--method: {method!r} is not {' or '.join(METHODS)}")
        if start not in STARTS:
            raise InputError(f"--start: {start!r} is not {' or '.join(STARTS)}")
        base = load_scenario(scenario)
        name, values = controller_gains(controller, gains, set_, base)
        topics = BagTopics(
            joint or joint_name(base.robot, base.joint),
            controller_state_topic,
            joint_states_topic,
            max_gap_periods,
        )
        recorded = read_log(log, base.step_s, topics)
        names = [n.strip() for n in fit.split(",") if n.strip()]
        result, summary = _fit_log(
            base,
            recorded,
            (name, values),
            names,
            method=cast("Method", method),
            starts=starts or 3,
            max_delay_steps=max_delay_steps,
            seed=seed,
            force=force,
            start=cast("Start", start),
        )
    assert log is not None and scenario is not None  # refused above otherwise
    _show_fit(result, summary, log, scenario, out=out, plot=plot)


def _identify_arm_reference(
    log: Path,
    scenario: Path,
    running: tuple[str, Path | None, list[str] | None],
    names: list[str],
    *,
    robot: Path | None,
    out: Path | None,
    plot: Path | None,
    starts: int,
    seed: int,
    force: bool,
    bag: tuple[str | None, float],
) -> None:
    """`identify --arm LOG --scenario ARM_SCENARIO`: the base and the controller that
    ran, then the fit (`arm_commands.identify_arm_reference_command`)."""
    from gaintune.arm_commands import identify_arm_reference_command
    from gaintune.sim.scenario import load_scenario

    if robot is not None:
        raise InputError("--arm LOG --scenario: the scenario names the robot; give no --robot")
    if plot is not None:
        raise InputError("--plot: not with --arm (arm_fit.json holds each joint's figures)")
    base = load_scenario(scenario)
    controller = controller_gains(*running, base)
    identify_arm_reference_command(
        log,
        scenario,
        base,
        controller,
        names,
        out=out,
        starts=starts,
        seed=seed,
        force=force,
        bag=bag,
    )


def _fit_log(
    base: Scenario,
    recorded: RobotLog | TorqueLog,
    controller: tuple[str, dict[str, float]],
    names: list[str],
    *,
    method: Method,
    starts: int,
    max_delay_steps: int,
    seed: int,
    force: bool,
    start: Start,
) -> tuple[FitResult | TorqueFit, str]:
    """The fit of the log and its summary line: a torque log by inverse dynamics, a
    reference log by simulating the robot's `controller` (name, gains) along it."""
    from gaintune.ident.fit import identify as run_identify
    from gaintune.ident.log import TorqueLog
    from gaintune.ident.regression import identify_torque

    if isinstance(recorded, TorqueLog):
        torque_fit = identify_torque(base, recorded, names)
        return torque_fit, (
            f"{torque_fit.samples_used} of {recorded.samples} samples (the joint moving), "
            f"inverse dynamics; RMS residual {torque_fit.rms_residual_nm:.3g} Nm, R^2 of the "
            f"torque {torque_fit.r_squared:.6f}"
        )
    started = time.monotonic()
    result = run_identify(
        base,
        recorded,
        *controller,
        names,
        method=method,
        starts=starts,
        max_delay_steps=max_delay_steps,
        seed=seed,
        progress=lambda what: err_console.print(f"identify: {what}", highlight=False),
        force=force,
        start=start,
    )
    return result, (
        f"{recorded.samples} samples, {result.evaluations} simulations in "
        f"{time.monotonic() - started:.1f} s; RMS residual "
        f"{result.rms_residual_rad:.3g} rad, R^2 of the tracking error "
        f"{result.r_squared:.6f}\n{_checks(result)}"
    )


def _checks(result: FitResult) -> str:
    """The acceptance checks' figures, and the lines of those a forced fit failed."""
    a = result.assessment
    white = a.whiteness
    r_squared, whiteness, validation = a.checks
    lines = [
        f"checks: whiteness {white.predictable_share:.1%} of the residual predictable "
        f"(at most {whiteness.threshold:.0%}; Ljung-Box Q {white.ljung_box_q:.4g} over "
        f"{white.lags} lags, p {white.ljung_box_p:.3g}), validation on the last "
        f"{a.residual_rad.size - a.fit_samples} samples {validation.figure:.3g} x the "
        f"fitted part's RMS residual (at most {validation.threshold:g}), R^2 at least "
        f"{r_squared.threshold:g}"
    ]
    assert result.scenario.calibration is not None
    lines += [f"forced: {line}" for line in result.scenario.calibration.forced]
    return "\n".join(lines)


def _show_fit(
    result: FitResult | TorqueFit,
    summary: str,
    log: Path,
    scenario: Path,
    *,
    out: Path | None,
    plot: Path | None,
) -> None:
    """`identify`'s summary and fitted values, then the calibrated scenario (`--out`) and
    the plot of recorded against simulated (`--plot`) if asked for."""
    from gaintune.ident.regression import TorqueFit
    from gaintune.tuner.best_gains import dump_yaml

    console.print(f"{log}: {summary}", soft_wrap=True, highlight=False)
    for key, value in result.fitted.items():
        console.print(
            f"  {key:14s} {value.value:12.6g} {value.unit:9s} "
            f"95 % [{value.ci95_low:.6g}, {value.ci95_high:.6g}]",
            highlight=False,
        )
    if out is not None:
        out.parent.mkdir(parents=True, exist_ok=True)
        written = absolute_paths_written(scenario, log)
        out.write_text(dump_yaml(portable(result.scenario, out.parent, written)))
        console.print(f"wrote {out}")
    if plot is not None:
        from gaintune.plots import save_fit_plot, save_torque_fit_plot

        if isinstance(result, TorqueFit):
            save_torque_fit_plot(result, plot)
        else:
            save_fit_plot(result, plot)
        console.print(f"wrote {plot}")
