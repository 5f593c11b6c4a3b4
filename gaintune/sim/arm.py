"""Full-arm mode: the moving joints integrated with pinocchio's multibody dynamics.

Each joint runs its own controller instance (decentralised, as in the paper) through
the control stage the joint mode runs (`sim.control_stage`), compiled over chunks of lanes with
one joint per chunk. Forward dynamics for the whole batch is one `pin.abaInParallel`
call per physics step on arrays (nv, batch); the batch axis stays first everywhere else
and is transposed only at that call. Joints that do not move are locked at home by
`pin.buildReducedModel`, so with one moving joint this is the joint mode's plant.

Each physics step takes the rigid body's acceleration without friction (ABA at the step's
midpoint angle) and advances every joint by the joint mode's step (`sim.physics.link_step`:
friction of eq. (27) exact over the step, stick-slip at the instant the velocity reaches
zero) on its effective inertia 1 / (M^-1)_jj, with what the other joints' friction does
to it through M^-1 as a torque (`coupled_step`): friction acts through the whole mass
matrix, as on a real arm. For one moving joint this is the joint kernel's step.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass, replace
from functools import cache, lru_cache
from typing import Any

import numpy as np
import pinocchio as pin

from gaintune.sim import robot
from gaintune.sim.actuators import actuator_step, drive_ripple
from gaintune.sim.arm_friction import coupled_step, inverse_mass, weightless
from gaintune.sim.blocks import LaneRun, lane_run, prepare_run
from gaintune.sim.compiling import bind, compile_kernel
from gaintune.sim.control_stage import (
    LANE,
    Drives,
    Signals,
    WorkRows,
    control_stages,
    measured_position,
    run_over_chunks,
    sense_chunk,
)
from gaintune.sim.controllers import CONTROLLERS, ControllerSpec
from gaintune.sim.lanes import LANES, LanePlan
from gaintune.sim.metrics import Holds, Limits
from gaintune.sim.parallel import kernel_threads
from gaintune.sim.physics import (
    first_failure,
    link_coefficients,
    link_step,
    parked,
    within_bounds,
)
from gaintune.sim.plant import PlantInputs, plant_inputs
from gaintune.sim.scenario import Scenario

THREADS = max(1, min(os.cpu_count() or 1, 8))  # pinocchio's model pools, one data per thread
# pinocchio's batched ABA and RNEA run an OpenMP loop over the samples: each thread joins
# at the end of every call, 1000s of times a second. For a few samples the join costs
# more than it saves, and far more when another process holds the other core (measured
# on the 2-core machine with the other core busy: 77 us a call for one sample on two
# threads against 4 us on one, 7.9 ms against 0.56 ms for 256 samples), so a call gets
# a thread per ARM_SAMPLES_PER_THREAD samples, never more than the chunks' threads.
ARM_SAMPLES_PER_THREAD = 64


def dynamics_threads(batch: int) -> int:
    """How many threads pinocchio's batched calls over `batch` samples use."""
    return max(1, min(THREADS, kernel_threads(), batch // ARM_SAMPLES_PER_THREAD))


# -- the controllers of all joints of all samples, one compiled call per control step ----

start_chunk: Any = None  # bound per controller (`arm_kernels`)
control_chunk: Any = None


def _arm_start(
    params: np.ndarray,
    state: np.ndarray,
    buffer: np.ndarray,
    work: np.ndarray,
    recorded: np.ndarray,
    record_row: np.ndarray,
    signals: Signals,
    drives: Drives,
    rows: WorkRows,
    chunks_per_joint: int,
    first_chunk: int,
) -> None:
    for c in range(params.shape[0]):
        j = (first_chunk + c) // chunks_per_joint
        start_chunk(params, state, buffer, work, signals, drives, rows, c, j)


def _arm_control(
    params: np.ndarray,
    state: np.ndarray,
    buffer: np.ndarray,
    work: np.ndarray,
    recorded: np.ndarray,
    record_row: np.ndarray,
    signals: Signals,
    holds: Holds,
    drives: Drives,
    limits: Limits,
    rows: WorkRows,
    h: float,
    k: int,
    chunks_per_joint: int,
    first_chunk: int,
) -> None:
    """Control step k of a range of chunks from `first_chunk` on; the blocks
    (`sim.control_stage.Blocks`) of the range come first, in order."""
    for c in range(params.shape[0]):
        j = (first_chunk + c) // chunks_per_joint
        sense_chunk(work, signals, drives, c, j, k)
        control_chunk(
            params,
            state,
            buffer,
            work,
            recorded,
            record_row,
            signals,
            holds,
            drives,
            limits,
            rows,
            h,
            c,
            j,
            k,
        )


@cache
def arm_kernels(spec: ControllerSpec) -> tuple[Any, Any]:
    """(start, control) compiled for one controller, cached on disk like the joint kernel."""
    start, control = control_stages(spec)
    bound = {"start_chunk": start, "control_chunk": control}
    cached = CONTROLLERS.get(spec.name) is spec  # see `sim.runner.kernel_for`
    return (
        compile_kernel(
            bind(_arm_start, spec.name, **bound), f"{spec.name} arm start", "arm start", cached
        ),
        compile_kernel(
            bind(_arm_control, spec.name, **bound), f"{spec.name} arm", "arm control", cached
        ),
    )


# -- the plant ------------------------------------------------------------------------------


@dataclass(frozen=True)
class SampleFriction:
    """Each sample's own friction of eq. (27) on each moving joint, (B, J) each."""

    coulomb_nm: np.ndarray
    viscous_nm_s: np.ndarray


def _link_rows(inertia: np.ndarray, viscous: np.ndarray, h_s: float) -> np.ndarray:
    """(5, *shape) `link_coefficients` of each joint (and sample) from arrays of one shape."""
    rows = [
        link_coefficients(d, f, h_s) for d, f in zip(inertia.ravel(), viscous.ravel(), strict=True)
    ]
    return np.stack(rows, axis=-1).reshape(5, *viscous.shape)


@dataclass(frozen=True)
class ArmPlant:
    inputs: PlantInputs
    pools: tuple[Any, Any]  # ModelPool without (also the controllers' model) and with payload
    inertial_pools: tuple[Any, Any]  # the same without gravity: M^-1 from ABA at rest
    # (2, J) D_jj at home without and with the payload: the inertia of a single moving
    # joint's step (and of the armature the inertia scale adds)
    inertia_home: np.ndarray

    def link(self, h_s: float) -> np.ndarray:
        """(2, 5, J): each joint's `link_coefficients` on its D_jj at home, without and
        with the payload, over physics steps of h_s (computed once per step length);
        (2, 5, B, J) for a plant with each sample's own friction (`with_friction`)."""
        by_step: dict[float, np.ndarray] = self.__dict__.setdefault("_link_by_step", {})
        if h_s not in by_step:
            viscous = np.asarray(self.inputs.viscous_nm_s, dtype=float)
            by_step[h_s] = np.array(
                [
                    _link_rows(np.broadcast_to(row, viscous.shape), viscous, h_s)
                    for row in self.inertia_home
                ]
            )
        return by_step[h_s]

    def with_friction(self, friction: SampleFriction, feedforward_fraction: float) -> ArmPlant:
        """This plant with each sample's own friction of eq. (27) on each joint, and the
        controllers' feedforward that fraction of it (as `plant_inputs` takes it from a
        scenario): a batch of B plants that differ only there, in one run."""
        coulomb, viscous = friction.coulomb_nm, friction.viscous_nm_s
        inputs = replace(
            self.inputs,
            coulomb_nm=coulomb,
            viscous_nm_s=viscous,
            ff_coulomb_nm=feedforward_fraction * coulomb,
            ff_viscous_nm_s=feedforward_fraction * viscous,
        )
        return replace(self, inputs=inputs)

    @property
    def joints(self) -> tuple[str, ...]:
        return self.inputs.joints

    @property
    def initial_rad(self) -> np.ndarray:
        return self.inputs.initial_rad


def _reduced(model: pin.Model, moving: list[int], home: np.ndarray) -> pin.Model:
    locked = [jid for jid in range(1, model.njoints) if jid not in moving]
    return pin.buildReducedModel(model, locked, home) if locked else model.copy()


def build_arm_plant(sc: Scenario) -> ArmPlant:
    model, _ = robot.load_model(sc.robot)
    home = robot.home_configuration(sc.robot, sc.home)
    names = robot.moving_joint_names(sc.robot, sc.joints)
    ids = [robot.joint_id(model, n) for n in names]
    focus_name = robot.joint_name(sc.robot, sc.joint)
    if focus_name not in names:
        raise robot.RobotError(f"joint: {focus_name!r} is not among the moving joints")
    reduced = _reduced(model, ids, home)
    loaded = (
        _reduced(robot.with_payload(model, sc.payload.mass_kg, sc.payload.frame), ids, home)
        if sc.payload is not None
        else reduced
    )
    q_home = np.array([home[model.joints[jid].idx_q] for jid in ids])
    q_reduced_home = pin.neutral(reduced)
    q_reduced_home[:] = q_home
    inertia_home = np.stack(
        [np.diag(pin.crba(m, m.createData(), q_reduced_home)).copy() for m in (reduced, loaded)]
    )
    nominal_inertia = inertia_home[0].copy()  # the controllers' D, before the plant's error
    if sc.inertia_scale != 1.0:
        # the plant's inertia error as armature on each moving joint: D_jj at home scaled
        armature = (sc.inertia_scale - 1.0) * nominal_inertia
        reduced, loaded = reduced.copy(), loaded.copy()
        for m in (reduced, loaded):
            m.armature = m.armature + armature
        inertia_home = inertia_home + armature
    return ArmPlant(
        inputs=plant_inputs(sc, names, [jid - 1 for jid in ids], q_home, nominal_inertia),
        pools=(pin.ModelPool(reduced, THREADS), pin.ModelPool(loaded, THREADS)),
        inertial_pools=(
            pin.ModelPool(weightless(reduced), THREADS),
            pin.ModelPool(weightless(loaded), THREADS),
        ),
        inertia_home=inertia_home,
    )


@lru_cache(maxsize=16)
def _arm_plant_from_json(scenario_json: str) -> ArmPlant:
    return build_arm_plant(Scenario.model_validate_json(scenario_json))


def arm_plant_of(scenario: Scenario) -> ArmPlant:
    return _arm_plant_from_json(scenario.model_dump_json())


# -- the closed loop ------------------------------------------------------------------------


def physics_step(
    plant: ArmPlant,
    q: np.ndarray,
    v: np.ndarray,
    link_nm: np.ndarray,
    ripple_nm: np.ndarray,
    *,
    drive: tuple[np.ndarray, ...],
    i: int,
    h: float,
    accel: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """One physics step of (B, J) states: the rigid body's acceleration without friction
    (ABA, at the step's midpoint angle), then every joint's `sim.physics.link_step` with
    its own friction and the actuator's ripple (`ripple_nm`) on its own joint: on the
    joint's D_jj for one moving joint (the joint kernel's step, with pinocchio's gravity
    for its table), else on 1 / (M^-1)_jj with the other joints' friction acting through
    M^-1 (`coupled_step`)."""
    inputs = plant.inputs
    loaded = 1 if i >= inputs.payload_step else 0
    midpoint = q + 0.5 * h * v
    threads = dynamics_threads(q.shape[0])
    pin.abaInParallel(threads, plant.pools[loaded], midpoint.T, v.T, link_nm.T, accel)
    free = accel.T  # (batch, nv): the rigid body's acceleration without friction
    if q.shape[1] == 1:  # M^-1 is 1 / D: the joint kernel's step
        net = plant.inertia_home[loaded] * free
        link = plant.link(h)[loaded]
        return link_step(q, v, net, ripple_nm, link, h, inputs.coulomb_nm, drive)
    delassus = inverse_mass(plant.inertial_pools[loaded], midpoint, threads=threads)
    return coupled_step(
        q, v, free, delassus=delassus, ripple_nm=ripple_nm, drive=drive, h_s=h, inputs=inputs
    )


class LaneRows:
    """(B, J) arrays to and from one row of the joint-major lane block."""

    def __init__(self, lanes: np.ndarray, plan: LanePlan, joints: int) -> None:
        self.view = lanes.reshape(joints, plan.n_chunks, -1, LANES)
        self.plan = plan

    def put(self, row: str, values: np.ndarray) -> None:
        """values (B, J): each lane gets its sample's value."""
        lanes = values.T[:, self.plan.sample]
        self.view[:, :, LANE.rows[row], :] = lanes.reshape(self.view.shape[0], -1, LANES)

    def get(self, row: str) -> np.ndarray:
        lanes = self.view[:, :, LANE.rows[row], :].reshape(self.view.shape[0], -1)
        return np.ascontiguousarray(lanes[:, self.plan.first_lane].T)


def run_arm(
    plant: ArmPlant,
    spec: ControllerSpec,
    gains: np.ndarray,
    scenario: Scenario,
    *,
    recorded: np.ndarray | None = None,
    timings: dict[str, float] | None = None,
) -> LaneRun:
    """B closed loops of all moving joints, gains (B, J, n_gains).

    `timings`, when given, receives the seconds spent in the controllers (with the
    nominal model terms) and in the dynamics."""
    inputs = plant.inputs
    recorded = np.zeros(0, dtype=np.int64) if recorded is None else recorded
    batch, joints = gains.shape[0], gains.shape[1]
    n, substeps, h = inputs.time_s.size, inputs.substeps, inputs.step_s
    h_p = h / substeps
    run = prepare_run(spec, gains, scenario, inputs, recorded)
    blocks, plan = run.blocks, run.plan
    rows = LaneRows(blocks.work, plan, joints)
    kernel_start, kernel_control = arm_kernels(spec)
    run_over_chunks(kernel_start, blocks, run.signals, run.drives, run.rows, plan.n_chunks)
    q = np.tile(inputs.initial_rad, (batch, 1))
    v = np.zeros((batch, joints))
    x1, x2 = np.zeros((batch, joints)), np.zeros((batch, joints))
    zeros = np.zeros((joints, batch), order="F")
    accel = np.zeros((joints, batch), order="F")
    fail = np.full(batch, -1, dtype=np.int64)
    cfg = scenario.metrics
    control_s = dynamics_s = 0.0
    for k in range(n):
        clock = time.perf_counter()
        rows.put("q", q)
        rows.put("v", v)
        if spec.uses_model:  # C0 q' + G0 of the nominal model at the measured state
            y = measured_position(q, inputs.noise_q[:, k], inputs.encoder_step_rad)
            vm = v + inputs.noise_v[:, k]
            nle = pin.rneaInParallel(dynamics_threads(batch), plant.pools[0], y.T, vm.T, zeros)
            rows.put("tau_model", np.reshape(nle, (joints, batch)).T)
        run_over_chunks(kernel_control, blocks, *run.inputs(h), k, plan.n_chunks)
        applied = rows.get("applied")
        control_s += time.perf_counter() - clock
        clock = time.perf_counter()
        for j in range(substeps):
            i = k * substeps + j
            link, weighted, x1_after, x2_after = actuator_step(inputs.actuator, x1, x2, applied)
            drive = drive_ripple(inputs.actuator, applied, (x1, x2), (x1_after, x2_after))
            x1, x2 = x1_after, x2_after  # eq. (26)
            net = link - inputs.external_nm[:, i]
            q, v = physics_step(
                plant, q, v, net, weighted - link, drive=drive, i=i, h=h_p, accel=accel
            )
        dynamics_s += time.perf_counter() - clock
        r = run.signals.r[:, k]
        within = within_bounds(r - q, v, cfg.divergence_error_rad, cfg.divergence_velocity_rad_s)
        ok = np.all(within, axis=1)  # a sample fails as a whole: any of its joints
        if not ok.all():
            fail = first_failure(fail, ok, k)
            sample_ok = ok[:, None]
            q = parked(sample_ok, q, inputs.initial_rad)
            v, x1, x2 = (parked(sample_ok, state, 0.0) for state in (v, x1, x2))
    if timings is not None:
        timings["control_s"] = timings.get("control_s", 0.0) + control_s
        timings["dynamics_s"] = timings.get("dynamics_s", 0.0) + dynamics_s
    return lane_run(blocks, plan, run.rows, joints=joints, fail_step=fail, recorded=recorded)
