"""`gaintune identify --arm LOG --robot URDF`: whole-arm identification from a torque
log of every joint, and `gaintune excite --arm --robot URDF`: its excitation
(`ident.arm`)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

from gaintune.console import console, err_console
from gaintune.sim.errors import InputError

if TYPE_CHECKING:
    import pinocchio as pin

    from gaintune.ident.arm import ArmFit


SELF_COLLISION_WARNING = (
    "warning: self-collision and the workspace are NOT checked; look at the plan in a "
    "viewer (or run it slowly) before the robot follows it"
)


def _arm_model(robot: Path | None) -> tuple[bytes, pin.Model]:
    """The URDF's bytes and its pinocchio model, refused unless every joint is a
    single-coordinate one."""
    from gaintune.sim.robot import read_urdf
    from gaintune.sim.scenario import UrdfRobot
    from gaintune.sim.urdf import model_from_urdf

    if robot is None:
        raise InputError("--arm: give the arm's URDF with --robot URDF")
    urdf = read_urdf(UrdfRobot(urdf=str(robot)))
    model = model_from_urdf(urdf, f"--robot {robot}")
    if model.nq != model.nv or any(model.joints[j].nv != 1 for j in range(1, model.njoints)):
        raise InputError(
            f"--robot {robot}: whole-arm identification takes revolute and prismatic joints "
            "only (a continuous joint has two coordinates in pinocchio)"
        )
    return urdf, model


def excite_arm_command(
    robot: Path | None,
    out: Path,
    *,
    duration_s: float,
    excursion_rad: float,
    iterations: int,
    seed: int,
    plan_format: str = "csv",
) -> None:
    """Optimise a whole-arm plan and write it as a CSV (t, <joint>.q, <joint>.v) or as a
    bag of one JointTrajectory (`plan_format` "rosbag2")."""
    from gaintune.ident.arm.excitation import (
        BASE_HZ,
        arm_plan,
        whole_periods,
        write_arm_plan,
        write_arm_plan_bag,
    )

    _, model = _arm_model(robot)
    if not whole_periods(duration_s):
        period_s = 1.0 / BASE_HZ
        raise InputError(
            f"--duration-s: {duration_s:g} s is not a whole number of the plan's {period_s:g} s "
            f"periods, so the arm would stop moving at its end (give {period_s:g}, "
            f"{2 * period_s:g}, ... s: the plan then ends at rest at home)"
        )
    plan = arm_plan(
        model, duration_s, excursion_rad=excursion_rad, seed=seed, max_iterations=iterations
    )
    out.parent.mkdir(parents=True, exist_ok=True)
    if plan_format == "rosbag2":
        write_arm_plan_bag(plan, out)
    else:
        write_arm_plan(plan, str(out))
    err_console.print(SELF_COLLISION_WARNING, highlight=False, soft_wrap=True)
    console.print(
        f"wrote {out}: {len(plan.joints)} joints, {plan.time_s.size} samples over "
        f"{duration_s:g} s; condition number {plan.condition_number:.3g} (start "
        f"{plan.initial_condition_number:.3g}; {plan.optimiser_message}); peak speed "
        f"{plan.peak_velocity_share:.0%} and peak torque {plan.peak_torque_share:.0%} of "
        "the URDF's limits (friction not included)",
        soft_wrap=True,
        highlight=False,
    )


def identify_arm_command(
    log: Path,
    robot: Path | None,
    out: Path | None,
    joint_states_topic: str | None,
    max_gap_periods: float,
) -> None:
    """Fit the arm's base parameters and friction to the log; print them with their
    intervals, the held-out validation and the checks; write the calibrated URDF and the
    report into `out` (a folder). Raises InputError (one line, exit 2 in the CLI)."""
    from gaintune.ident.arm import identify_arm
    from gaintune.ident.arm.base import parameter_names
    from gaintune.ident.arm.output import write_outputs
    from gaintune.ident.arm.reading import read_arm_log

    urdf, model = _arm_model(robot)
    joints = tuple(model.names[1:])
    recorded = read_arm_log(log, joints, joint_states_topic, max_gap_periods)
    fit = identify_arm(model, recorded)
    _print_fit(log, fit)
    if out is not None:
        for path in write_outputs(fit, urdf, parameter_names(model), out, str(robot)):
            console.print(f"wrote {path}")


def _print_fit(log: Path, fit: ArmFit) -> None:
    """The fit's figures, one line each."""
    console.print(
        f"{log}: {len(fit.joints)} joints, {fit.samples_fitted} samples fitted, "
        f"{fit.samples_validated} held out; {fit.projection.rank} base parameters, "
        f"condition number {fit.condition_number:.3g}, RMS residual (filtered) "
        f"{fit.rms_residual_nm:.3g} Nm",
        soft_wrap=True,
        highlight=False,
    )
    console.print("base parameters (least squares, Newey-West 95 %; consistent bodies):")
    for i, (name, v) in enumerate(fit.base_ls.items()):
        console.print(
            f"  {name:28s} {v.value:12.6g}  95 % [{v.ci95_low:.6g}, {v.ci95_high:.6g}]  "
            f"consistent {fit.base_consistent[i]:.6g}",
            highlight=False,
        )
    console.print("friction (coulomb Nm, viscous Nm s/rad, offset Nm; 95 %):")
    for joint, values in fit.friction.items():
        parts = [
            f"{kind} {v.value:.4g} [{v.ci95_low:.4g}, {v.ci95_high:.4g}]"
            for kind, v in values.items()
        ]
        console.print(f"  {joint:22s} " + ", ".join(parts), soft_wrap=True, highlight=False)
    console.print("held-out torque (last quarter): RMS error / noise floor:")
    for joint, check in fit.validation.items():
        console.print(
            f"  {joint:22s} {check.rms_error_nm:.4g} Nm / {check.noise_floor_nm:.4g} Nm = "
            f"{check.ratio:.3g}",
            highlight=False,
        )
    converged = (
        "converged" if fit.consistency.success else f"not converged ({fit.consistency.message})"
    )
    console.print(
        f"checks: smallest eigenvalue of M(q) on the log's poses {fit.min_mass_eigenvalue:.4g} "
        f"kg m^2; consistent fit {converged}, residual sum of squares "
        f"+{fit.consistency.cost_increase:.3g} Nm^2 over the least squares'",
        soft_wrap=True,
        highlight=False,
    )
