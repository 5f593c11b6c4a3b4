"""`gaintune identify --arm LOG --robot URDF`: whole-arm identification from a torque
log of every joint; `gaintune identify --arm LOG --scenario ARM_SCENARIO`: from a
reference log, replayed in arm mode; and `gaintune excite --arm --robot URDF`: the
excitation (`ident.arm`)."""

from __future__ import annotations

import time
from pathlib import Path
from typing import TYPE_CHECKING

from gaintune.console import console, err_console
from gaintune.sim.errors import InputError

if TYPE_CHECKING:
    import pinocchio as pin

    from gaintune.ident.arm import ArmFit
    from gaintune.ident.arm.output_error import ArmReferenceFit
    from gaintune.sim.scenario import Scenario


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


def identify_arm_reference_command(
    log: Path,
    scenario_file: Path,
    base: Scenario,
    controller: tuple[str, dict[str, float]],
    names: list[str],
    *,
    out: Path | None,
    starts: int,
    seed: int,
    force: bool,
    bag: tuple[str | None, float],
) -> None:
    """Fit each joint's friction and the inertia scale of the arm-mode `base` to a
    reference log of every joint; print the values, intervals and each joint's checks;
    write calibrated.urdf (the scenario's URDF with the fitted friction),
    calibrated_arm.yaml and arm_fit.json into `out`. Raises InputError (one line, exit 2
    in the CLI; a refused fit one line per failed check)."""
    from gaintune.ident.arm.output_error import identify_arm_reference
    from gaintune.ident.arm.reading import read_arm_reference_log
    from gaintune.sim.arm import arm_plant_of
    from gaintune.sim.scenario import UrdfRobot

    if base.mode != "arm":
        raise InputError(f"--scenario {scenario_file}: with --arm, a scenario of mode: arm")
    if out is not None and not isinstance(base.robot, UrdfRobot):
        raise InputError(
            f"--out: the scenario's robot {base.robot!r} is not a URDF; give it as robot: "
            "{urdf: ...}, whose joints' <dynamics> then hold the fitted friction"
        )
    topic, max_gap_periods = bag
    joints = arm_plant_of(base).joints
    recorded = read_arm_reference_log(log, joints, base.step_s, topic, max_gap_periods)
    started = time.monotonic()
    fit = identify_arm_reference(
        base,
        recorded,
        controller,
        names,
        starts=starts,
        seed=seed,
        force=force,
        progress=lambda what: err_console.print(f"identify: {what}", highlight=False),
    )
    _print_reference_fit(log, fit, time.monotonic() - started)
    if out is not None:
        for path in _write_reference_outputs(fit, base, scenario_file, log, out):
            console.print(f"wrote {path}")


def _print_reference_fit(log: Path, fit: ArmReferenceFit, seconds: float) -> None:
    a = next(iter(fit.assessments.values()))
    console.print(
        f"{log}: {len(fit.joints)} joints, {a.residual_rad.size} samples ({a.fit_samples} "
        f"fitted, the rest held out), {fit.evaluations} plants in {fit.runs} arm-mode runs "
        f"in {seconds:.1f} s; RMS residual {fit.rms_residual_rad:.3g} rad, R^2 of the "
        f"tracking error {fit.r_squared:.6f}",
        soft_wrap=True,
        highlight=False,
    )
    for key, value in fit.fitted.items():
        console.print(
            f"  {key:32s} {value.value:12.6g} {value.unit:9s} "
            f"95 % [{value.ci95_low:.6g}, {value.ci95_high:.6g}]",
            highlight=False,
        )
    console.print("checks per joint (whiteness at most 50 %, validation at most 1.5, R^2 0.9):")
    for joint, assessed in fit.assessments.items():
        r_squared, whiteness, validation = assessed.checks
        console.print(
            f"  {joint:22s} whiteness {whiteness.figure:.1%}, validation "
            f"{validation.figure:.3g}, R^2 {r_squared.figure:.6f}",
            highlight=False,
        )
    for line in fit.forced:
        console.print(f"forced: {line}", soft_wrap=True, highlight=False)


def _write_reference_outputs(
    fit: ArmReferenceFit, base: Scenario, scenario_file: Path, log: Path, out: Path
) -> list[Path]:
    """calibrated.urdf (the base's URDF, each joint's <dynamics> the fitted friction),
    calibrated_arm.yaml (the base on it, the inertia scale fitted, the record of the
    fit) and arm_fit.json in `out`."""
    import json

    from gaintune.calibrated_file import absolute_paths_written, portable
    from gaintune.ident.arm.output import REPORT_NAME, SCENARIO_NAME, URDF_NAME, calibrated_urdf
    from gaintune.ident.arm.output_error import reference_fit_report
    from gaintune.sim.robot import read_urdf
    from gaintune.sim.scenario import UrdfRobot
    from gaintune.tuner.best_gains import dump_yaml

    assert isinstance(base.robot, UrdfRobot)  # refused before the fit otherwise
    out.mkdir(parents=True, exist_ok=True)
    urdf_path = out / URDF_NAME
    urdf = calibrated_urdf(read_urdf(base.robot), None, base.robot.urdf, fit.friction)
    urdf_path.write_bytes(urdf)
    robot = UrdfRobot(urdf=str(urdf_path.resolve()), package_dirs=base.robot.package_dirs)
    calibrated = fit.scenario.replace(robot=robot.model_dump())
    written = absolute_paths_written(scenario_file, log) - {Path(base.robot.urdf).resolve()}
    scenario_path, report_path = out / SCENARIO_NAME, out / REPORT_NAME
    scenario_path.write_text(dump_yaml(portable(calibrated, out, written)))
    report_path.write_text(json.dumps(reference_fit_report(fit), indent=2) + "\n")
    return [urdf_path, scenario_path, report_path]
