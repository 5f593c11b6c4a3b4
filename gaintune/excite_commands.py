"""`gaintune excite`: the excitation plan a robot's controller follows while its log is
recorded, for one joint (simulated with the robot's controller and gains, kept inside the
joint's limits) or with --arm for the whole arm."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated, cast

import typer

from gaintune.console import console, err_console, user_errors
from gaintune.ident import ROBOT_CONTROLLER
from gaintune.identify_commands import (
    ControllerOption,
    GainsOption,
    SetOption,
    controller_gains,
)
from gaintune.sim.errors import InputError
from gaintune.sim.scenario import Scenario

if TYPE_CHECKING:
    from gaintune.ident.excitation import Kind, Plan

PLAN_FORMATS = ("csv", "rosbag2")  # how `excite` writes a plan


def excite(
    *,
    out: Annotated[
        Path,
        typer.Option(
            help="CSV to write: t_s, r_rad (absolute angle); with --format rosbag2 a bag folder; "
            "with --arm: t, <joint>.q, <joint>.v"
        ),
    ],
    scenario: Annotated[
        Path | None, typer.Argument(help="the joint's scenario YAML (mode: joint)")
    ] = None,
    kind: Annotated[str, typer.Option(help="chirp, multisine or steps")] = "multisine",
    amplitude_rad: Annotated[float, typer.Option(help="largest excursion from home")] = 0.2,
    band_hz: Annotated[
        tuple[float, float], typer.Option(help="LOW HIGH: the band to excite (Hz)")
    ] = (0.5, 5.0),
    duration_s: Annotated[float, typer.Option(help="length of the plan")] = 8.0,
    controller: ControllerOption = ROBOT_CONTROLLER,
    gains: GainsOption = None,
    set_: SetOption = None,
    seed: Annotated[int, typer.Option(help="the random steps' seed")] = 0,
    plan_format: Annotated[
        str,
        typer.Option(
            "--format",
            help="csv, or rosbag2: one JointTrajectory for the joint trajectory controller "
            "(ros2 bag play); with --arm too",
        ),
    ] = "csv",
    arm: Annotated[
        bool,
        typer.Option(
            "--arm",
            help="a whole-arm plan for --robot URDF: a Fourier series per joint optimised "
            "for the identification's condition number (self-collision NOT checked)",
        ),
    ] = False,
    robot: Annotated[Path | None, typer.Option(help="with --arm: the arm's URDF")] = None,
    excursion_rad: Annotated[
        float, typer.Option(min=0.01, help="with --arm: the largest excursion from home")
    ] = 1.0,
    iterations: Annotated[
        int, typer.Option(min=1, max=1000, help="with --arm: the optimiser's iterations")
    ] = 60,
) -> None:
    """Write an excitation plan for the robot's controller to follow while q is logged.

    The plan is simulated with the controller and gains: the amplitude is reduced until
    the simulated angle, speed and torque stay within 90 % of the joint's limits (the
    URDF's, or the scenario's torque_limit_nm).

    With --arm --robot URDF: every joint at once, a finite Fourier series per joint
    optimised for the whole-arm identification's condition number inside the URDF's
    position, velocity and effort limits; self-collision is not checked."""
    from gaintune.ident.excitation import KINDS, make_plan
    from gaintune.sim.scenario import load_scenario

    with user_errors():
        if plan_format not in PLAN_FORMATS:
            raise InputError(f"--format: {plan_format!r} is not {' or '.join(PLAN_FORMATS)}")
    if arm:
        from gaintune.arm_commands import excite_arm_command

        with user_errors():
            if scenario is not None:
                raise InputError("--arm: the plan is for --robot URDF; give no scenario")
            excite_arm_command(
                robot,
                out,
                duration_s=duration_s,
                excursion_rad=excursion_rad,
                iterations=iterations,
                seed=seed,
                plan_format=plan_format,
            )
        return
    with user_errors():
        if scenario is None:
            raise InputError("excite: give the joint's scenario (or --arm --robot URDF)")
        if kind not in KINDS:
            raise InputError(f"--kind: {kind!r} is not one of {', '.join(KINDS)}")
        base = load_scenario(scenario)
        name, values = controller_gains(controller, gains, set_, base)
        plan = make_plan(
            base,
            cast("Kind", kind),
            amplitude_rad=amplitude_rad,
            band_hz=band_hz,
            duration_s=duration_s,
            controller=name,
            gains=values,
            seed=seed,
        )
        _write_plan(plan, out, plan_format, base)
    limits = plan.limits
    if plan.amplitude_rad < plan.requested_amplitude_rad:
        err_console.print(
            f"amplitude reduced from {plan.requested_amplitude_rad:.4g} to "
            f"{plan.amplitude_rad:.4g} rad to stay within the joint's limits"
        )
    console.print(
        f"wrote {out}: {kind}, {plan.time_s.size} samples over {duration_s:g} s, "
        f"{band_hz[0]:g}-{band_hz[1]:g} Hz, amplitude {plan.amplitude_rad:.4g} rad about "
        f"home {plan.home_rad:.4g} rad\nsimulated with {name}: angle "
        f"[{plan.peak_position_rad[0]:.4g}, {plan.peak_position_rad[1]:.4g}] rad (limits "
        f"[{limits.lower_rad:.4g}, {limits.upper_rad:.4g}]), speed "
        f"{plan.peak_velocity_rad_s:.3g} rad/s (limit {limits.velocity_rad_s:.3g}), torque "
        f"{plan.peak_torque_nm:.3g} Nm (limit {limits.torque_nm:.3g})"
    )


def _write_plan(plan: Plan, out: Path, plan_format: str, base: Scenario) -> None:
    """The plan as a CSV, or as a bag of one JointTrajectory of every joint of the
    robot, the others held at home (`ident.rosbag_plan`)."""
    from gaintune.ident.excitation import write_plan
    from gaintune.ident.rosbag_plan import write_plan_bag
    from gaintune.sim.robot import home_angle, joint_name, moving_joint_names

    out.parent.mkdir(parents=True, exist_ok=True)
    if plan_format == "csv":
        write_plan(plan, str(out))
        return
    joints = moving_joint_names(base.robot, None)
    home_rad = {n: home_angle(base.robot, base.home, n) for n in joints}
    write_plan_bag(plan, out, joint_name(base.robot, base.joint), home_rad)
