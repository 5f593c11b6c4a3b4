"""Batched closed-loop simulation: `simulate(scenario, controller, gains)`.

`gains` holds B gain sets; the B closed loops run at once in the controller's compiled
kernel and come back as one `SimResult` (python-control style: a result object, and a
failed run is data, `success=False`, not an exception). Metrics are computed inside the
loop; trajectories are kept only for the samples `record` asks for (a trajectory
reference's tracking metrics come from the recording: `sim.tracking`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import fields
from functools import cache
from typing import Any

import numpy as np

from gaintune.sim import robot
from gaintune.sim.arm import arm_plant_of, run_arm
from gaintune.sim.blocks import (
    LaneRun,
    Record,
    SampleInputs,
    lane_run,
    prepare_run,
    recorded_samples,
)
from gaintune.sim.control_stage import run_over_chunks
from gaintune.sim.controllers import CONTROLLERS, ControllerSpec, GainError, get_controller
from gaintune.sim.errors import InputError
from gaintune.sim.kernel import PLANT_LANES, JointBody, make_joint_kernel
from gaintune.sim.lanes import LanePlan
from gaintune.sim.objective import ObjectiveWeights
from gaintune.sim.plant import JointPlant, command_torque_limit_nm, joint_plant_of
from gaintune.sim.plant_rows import PlantRows, plant_rows, rows_of, shared_scenario
from gaintune.sim.result import SimResult, finish
from gaintune.sim.scenario import Scenario, TrajectoryReference

DEFAULT_WEIGHTS = ObjectiveWeights()


@cache
def kernel_for(spec: ControllerSpec) -> Any:
    """The joint kernel of a controller. Only registered controllers use the disk cache:
    it is keyed on `sim/`'s sources, which do not include a controller defined elsewhere."""
    return make_joint_kernel(spec, cache=CONTROLLERS.get(spec.name) is spec)


def run_joint(
    spec: ControllerSpec,
    matrix: np.ndarray,
    scenario: Scenario,
    recorded: np.ndarray,
    *,
    plants: tuple[PlantRows, np.ndarray] | None = None,
) -> tuple[JointPlant, LaneRun]:
    """B closed loops of the single-joint plant in the controller's compiled kernel; with
    `plants` (the rows, and each sample's row), each sample on its own plant, and
    `scenario` what they share (`sim.plant_rows`)."""
    plant = joint_plant_of(scenario)
    rows, of_sample = plants or (rows_of(plant), np.zeros(matrix.shape[0], dtype=np.int64))
    samples = SampleInputs(  # (J = 1, B)
        **{f.name: getattr(rows, f.name)[None, of_sample] for f in fields(SampleInputs)}
    )
    run = prepare_run(spec, matrix[:, None, :], scenario, plant.inputs, recorded, samples=samples)
    lanes = lane_plants(plant, rows, of_sample, run.plan)
    body = joint_body(plant, scenario, rows=rows, lanes=lanes)
    run_over_chunks(kernel_for(spec), run.blocks, *run.inputs(scenario.step_s), body)
    return plant, lane_run(
        run.blocks, run.plan, run.rows, joints=1, fail_step=None, recorded=recorded
    )


def lane_plants(
    plant: JointPlant, rows: PlantRows, of_sample: np.ndarray, plan: LanePlan
) -> np.ndarray:
    """Each lane's rows of `PLANT_LANES`: its sample's plant (row `of_sample`)."""
    link = rows.link(plant.inputs.step_s / plant.inputs.substeps)[of_sample]
    table = of_sample * rows.gravity_nm[0].size  # where the plant's two tables start
    columns = {
        "link_before": link[:, 0],
        "link_after": link[:, 1],
        "coulomb": rows.coulomb_nm[of_sample],
        "x1": rows.initial_x[of_sample, 0],
        "x2": rows.initial_x[of_sample, 1],
        "table": table.astype(float),
    }
    return PLANT_LANES.pack(columns, plan)


def joint_body(
    plant: JointPlant, scenario: Scenario, *, rows: PlantRows, lanes: np.ndarray
) -> JointBody:
    """What the joint kernel reads of the plants: each lane's (`lanes`), their gravity
    tables (`rows`), the controllers' model, the physics grid, the actuator, the payload
    instant and the divergence bounds."""
    inputs, cfg = plant.inputs, scenario.metrics
    return JointBody(
        lanes=lanes,
        gravity=rows.gravity_nm.ravel(),
        nominal_gravity=plant.nominal_gravity_nm,
        gravity_start_rad=plant.gravity_start_rad,
        gravity_step_rad=plant.gravity_step_rad,
        external_nm=inputs.external_nm[0],
        actuator=inputs.actuator,
        substeps=inputs.substeps,
        payload_step=rows.payload_step,
        error_limit_rad=cfg.divergence_error_rad,
        velocity_limit_rad_s=cfg.divergence_velocity_rad_s,
    )


def simulate(
    scenario: Scenario,
    controller: str | ControllerSpec,
    gains: Mapping[str, Any] | np.ndarray | None = None,
    *,
    record: Record = False,
    weights: ObjectiveWeights = DEFAULT_WEIGHTS,
) -> SimResult:
    """Run B closed loops of `controller` on `scenario`, B = number of gain sets.

    Args:
        scenario: the validated scenario.
        controller: a registered name ("pid", "smc", "ladrc", "dosmc") or its spec.
        gains: (B, n_gains) in the controller's gain order, or a mapping name -> scalar or
            (B,) array; missing names take their defaults. In arm mode also (B, J, n_gains):
            each moving joint its own gains, in the arm's joint order (`fixed_gains`
            still hold their joints).
        record: keep the error and the commanded torque (R, N) of every sample (True) or
            of the given sample indices, for plots; metrics never need it.
        weights: objective weights for `result.objective`.

    Example:
        >>> from gaintune.sim.scenario import Scenario
        >>> r = simulate(Scenario(duration_s=1.0), "pid", {"kp": [200.0, 400.0]})
        >>> r.metrics["rise_time_s"].shape
        (2,)
    """
    spec = get_controller(controller) if isinstance(controller, str) else controller
    check_initial_state(scenario, spec)
    if isinstance(gains, np.ndarray) and gains.ndim == 3:
        matrix = per_joint_matrix(spec, gains, scenario)
    else:
        matrix = spec.gain_matrix(gains)
    asked = recorded_samples(record, matrix.shape[0])
    # the tracking metrics of a trajectory are computed from the recorded errors
    recorded = np.arange(matrix.shape[0]) if follows_trajectory(scenario) else asked
    if scenario.mode == "arm":
        arm = arm_plant_of(scenario)
        gains = arm_gains(scenario, spec, matrix, arm.joints)
        inputs, run = arm.inputs, run_arm(arm, spec, gains, scenario, recorded=recorded)
    else:
        plant, run = run_joint(spec, matrix, scenario, recorded)
        inputs = plant.inputs
    return finish(scenario, spec, matrix, inputs=inputs, run=run, weights=weights, asked=asked)


def simulate_plants(
    scenarios: Sequence[Scenario],
    controller: str | ControllerSpec,
    gains: Mapping[str, Any] | np.ndarray | None = None,
    *,
    plant: Sequence[int] | np.ndarray | None = None,
    record: Record = False,
    weights: ObjectiveWeights = DEFAULT_WEIGHTS,
) -> SimResult:
    """Run B closed loops in one call, each sample with its own gains and its own plant:
    sample i on the plant of `scenarios[plant[i]]` (default: B = len(scenarios), sample i
    on scenario i). The scenarios may differ only in their plants (`sim.plant_rows`: the
    inertia scale, friction, payload, actuator gain and delay) and names, and a sample's
    results are those `simulate(scenarios[plant[i]], controller, its gains)` gives, to
    the bit.

    `gains` as for `simulate` (joint mode): B gain sets, or one for every sample. The
    result's `scenario` is the first.

    Example:
        >>> from gaintune.sim.scenario import Scenario
        >>> base = Scenario(duration_s=1.0)
        >>> plants = [base, base.model_copy(update={"control_delay_steps": 3})]
        >>> simulate_plants(plants, "pid").success.shape
        (2,)
    """
    spec = get_controller(controller) if isinstance(controller, str) else controller
    of_sample = _plant_of_sample(scenarios, plant)
    first = scenarios[0]
    for sc in scenarios:
        check_initial_state(sc, spec)
    matrix = spec.gain_matrix(gains)
    if matrix.shape[0] == 1:
        matrix = np.repeat(matrix, of_sample.size, axis=0)
    if matrix.shape[0] != of_sample.size:
        raise GainError(f"{spec.name}: {matrix.shape[0]} gain sets for {of_sample.size} samples")
    asked = recorded_samples(record, matrix.shape[0])
    recorded = np.arange(matrix.shape[0]) if follows_trajectory(first) else asked
    shared = shared_scenario(first)
    rows = plant_rows(scenarios)
    joint, run = run_joint(spec, matrix, shared, recorded, plants=(rows, of_sample))
    return finish(first, spec, matrix, inputs=joint.inputs, run=run, weights=weights, asked=asked)


def _plant_of_sample(
    scenarios: Sequence[Scenario], plant: Sequence[int] | np.ndarray | None
) -> np.ndarray:
    """(B,) each sample's scenario; InputError unless there are joint-mode scenarios and
    every sample names one."""
    if not scenarios or scenarios[0].mode != "joint":
        raise InputError("plants: one scenario or more, in mode: joint")
    of_sample = np.arange(len(scenarios)) if plant is None else np.asarray(plant, dtype=np.int64)
    named = of_sample.ndim == 1 and of_sample.size > 0
    if not named or of_sample.min() < 0 or of_sample.max() >= len(scenarios):
        raise InputError(f"plant: a scenario index in 0..{len(scenarios) - 1} per sample")
    return of_sample


def follows_trajectory(scenario: Scenario) -> bool:
    """Whether a moving joint's reference is a trajectory (it has tracking metrics)."""
    specs = [scenario.reference, *scenario.references.values()]
    return any(isinstance(spec, TrajectoryReference) for spec in specs)


def per_joint_matrix(spec: ControllerSpec, gains: np.ndarray, scenario: Scenario) -> np.ndarray:
    """(B, J, n_gains) per-joint gains, each joint's checked like a gain matrix."""
    if scenario.mode != "arm":
        raise GainError(f"{spec.name}: gains per joint (B, J, n_gains) need mode: arm")
    for j in range(gains.shape[1]):
        spec.gain_matrix(gains[:, j, :])
    return np.asarray(gains, dtype=float)


def arm_gains(
    scenario: Scenario, spec: ControllerSpec, matrix: np.ndarray, joints: tuple[str, ...]
) -> np.ndarray:
    """(B, J, n_gains): the simulated gains on every joint but those in `fixed_gains`."""
    if matrix.ndim == 3:
        if matrix.shape[1] != len(joints):
            raise GainError(
                f"{spec.name}: gains for {matrix.shape[1]} joints, the arm moves {len(joints)}"
            )
        gains = matrix.copy()
    else:
        gains = np.repeat(matrix[:, None, :], len(joints), axis=1)
    for name, fixed in scenario.fixed_gains.items():
        row = spec.gain_matrix({**spec.defaults(), **fixed})[0]
        gains[:, joints.index(name), :] = row
    return gains


def check_initial_state(scenario: Scenario, spec: ControllerSpec) -> None:
    """InputError if the scenario starts `spec` running and `spec` cannot (no `warm`), or
    with a command the controller could not have given (beyond the joint's limit)."""
    initial = scenario.initial_state
    if initial is None or initial.command_nm is None:
        return
    limit_nm = command_torque_limit_nm(scenario, scenario.joint)
    if abs(initial.command_nm) > limit_nm:
        raise InputError(
            f"initial_state.command_nm: {initial.command_nm:g} Nm is beyond the joint's "
            f"command limit of {limit_nm:g} Nm"
        )
    if spec.warm is None:
        raise InputError(
            f"initial_state.command_nm: {spec.name} can only start at rest (its state "
            "depends on its own history, not just on the command it gives); "
            "controllers that can start running: "
            + ", ".join(name for name, c in CONTROLLERS.items() if c.warm is not None)
        )


def check_scenario(scenario: Scenario) -> None:
    """Raise the InputError a simulation of this scenario would raise about its robot:
    unknown robot, joint or payload frame, a home of the wrong size (cheap; no run)."""
    model, _ = robot.load_model(scenario.robot)
    robot.joint_id(model, scenario.joint)
    robot.home_configuration(scenario.robot, scenario.home)
    for name in scenario.joints or []:
        robot.joint_id(model, name)
    if scenario.payload is not None and not model.existFrame(scenario.payload.frame):
        raise robot.RobotError(f"payload.frame: unknown frame {scenario.payload.frame!r}")
