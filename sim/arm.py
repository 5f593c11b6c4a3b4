"""Full-arm mode: the moving joints integrated with pinocchio's multibody dynamics.

Each joint runs its own controller instance (decentralised, as in the paper) through
the very `step` functions of the joint mode, compiled into one kernel over (batch,
joint). Forward dynamics for the whole batch is one `pin.abaInParallel` call per
physics step on arrays (nv, batch); the batch axis stays first everywhere else and is
transposed only at that call. Joints that do not move are locked at home by
`pin.buildReducedModel`, so with one moving joint this is the joint mode's plant.

Friction, eq. (27), is applied implicitly per joint after the rigid-body step, with the
joint's own inertia at home as its scale: exact for one joint, a diagonal approximation
of the coupled stick-slip problem otherwise (stable, no creep at rest).
"""

from __future__ import annotations

import os
import time
import types
from collections.abc import Callable
from dataclasses import dataclass
from functools import cache, lru_cache
from typing import Any

import numba as nb
import numpy as np
import pinocchio as pin

from sim import robot, signals
from sim.actuators import actuator, actuator_step
from sim.controllers import ControllerSpec
from sim.scenario import Scenario

THREADS = max(1, min(os.cpu_count() or 1, 8))

# -- the controllers of all joints of all samples, one compiled call per control step ----

init: Any = None
step: Any = None


def _arm_init(params: np.ndarray, state: np.ndarray, y0: np.ndarray) -> None:
    for b in nb.prange(params.shape[0]):
        for j in range(params.shape[1]):
            init(params[b, j], state[b, j], y0[j])


def _arm_control(
    params: np.ndarray,
    state: np.ndarray,
    t: float,
    h: float,
    y: np.ndarray,
    v: np.ndarray,
    r: np.ndarray,
    rd: np.ndarray,
    rdd: np.ndarray,
    inertia0: np.ndarray,
    tau_model: np.ndarray,
    ff_c1: np.ndarray,
    ff_c2: np.ndarray,
    tau_max: np.ndarray,
    out: np.ndarray,
) -> None:
    for b in nb.prange(params.shape[0]):
        for j in range(params.shape[1]):
            out[b, j] = step(
                params[b, j],
                state[b, j],
                t,
                h,
                y[b, j],
                v[b, j],
                r[j],
                rd[j],
                rdd[j],
                inertia0[j],
                tau_model[b, j],
                ff_c1[j],
                ff_c2[j],
                tau_max[j],
            )


def _bind(template: Callable[..., None], name: str, spec: ControllerSpec) -> Any:
    namespace = {**template.__globals__, "init": spec.init, "step": spec.step}
    function = types.FunctionType(template.__code__, namespace, f"{template.__name__}_{name}")
    function.__qualname__ = function.__name__
    return nb.njit(cache=True, parallel=True, nogil=True)(function)


@cache
def arm_kernels(spec: ControllerSpec) -> tuple[Any, Any]:
    """(init, control) compiled for one controller, cached on disk like the joint kernel."""
    return _bind(_arm_init, spec.name, spec), _bind(_arm_control, spec.name, spec)


# -- the plant ------------------------------------------------------------------------------


@dataclass(frozen=True)
class ArmPlant:
    joints: tuple[str, ...]
    time_s: np.ndarray
    references: tuple[signals.Reference, ...]  # absolute angles, per moving joint
    initial_rad: np.ndarray  # (J,)
    noise_q: np.ndarray  # (J, N)
    noise_v: np.ndarray  # (J, N)
    external_nm: np.ndarray  # (J, N * substeps), d1 on the scenario's joint
    pools: tuple[
        Any, Any
    ]  # ModelPool without (also the controllers' nominal model) and with the payload
    payload_step: int
    inertia_home: np.ndarray  # (2, J) D_jj at home without and with the payload: friction scale
    inertia0: np.ndarray  # (J,) the controllers' nominal D, mismatch applied
    coulomb: np.ndarray
    viscous: np.ndarray
    ff_coulomb: np.ndarray
    ff_viscous: np.ndarray
    tau_max: np.ndarray
    actuator: np.ndarray
    focus: int  # index of the scenario's `joint` among the moving ones


def _reduced(model: pin.Model, moving: list[int], home: np.ndarray) -> pin.Model:
    locked = [jid for jid in range(1, model.njoints) if jid not in moving]
    return pin.buildReducedModel(model, locked, home) if locked else model.copy()


def build_arm_plant(sc: Scenario) -> ArmPlant:
    model, _ = robot.load_model(sc.robot)
    home = robot.home_configuration(sc.robot, sc.home)
    names = sc.joints or [str(model.names[j]) for j in range(1, model.njoints)]
    ids = [robot.joint_id(model, n) for n in names]
    focus_name = robot.joint_name(sc.robot, sc.joint)
    if focus_name not in names:
        raise robot.RobotError(f"joint: {focus_name!r} is not among the moving joints")
    focus = names.index(focus_name)
    reduced = _reduced(model, ids, home)
    loaded = (
        _reduced(robot.with_payload(model, sc.payload.mass_kg, sc.payload.frame), ids, home)
        if sc.payload is not None
        else reduced
    )
    h, n, substeps = sc.step_s, sc.n_steps, sc.physics_substeps
    t = np.arange(n) * h
    indices = [jid - 1 for jid in ids]
    q_home = np.array([home[model.joints[jid].idx_q] for jid in ids])
    refs = [signals.reference_signal(sc.references.get(name, sc.reference), t) for name in names]
    references = tuple(
        signals.Reference(
            r.position + q_home[j],
            r.velocity,
            r.acceleration,
            [(a, b, lo + q_home[j], hi + q_home[j]) for a, b, lo, hi in r.edges],
        )
        for j, r in enumerate(refs)
    )
    offsets = np.array([sc.references.get(name, sc.reference).offset_rad for name in names])
    noise_q, noise_v = np.zeros((len(names), n)), np.zeros((len(names), n))
    if sc.noise is not None:
        noise_q, noise_v = signals.measurement_noise(
            sc.noise.seed,
            sc.noise.position_snr_db,
            sc.noise.velocity_snr_db,
            [r.position for r in refs],
            n,
        )
    external = np.zeros((len(names), n * substeps))
    if sc.external_disturbance is not None:
        d = sc.external_disturbance
        t_phys = np.arange(n * substeps) * (h / substeps)
        external[focus] = signals.external_disturbance(
            t_phys, d.sine_nm, d.triangle_nm, d.offset_nm, d.t0_s, d.t1_s
        )
    q_reduced_home = pin.neutral(reduced)
    q_reduced_home[:] = q_home
    inertia_home = np.stack(
        [np.diag(pin.crba(m, m.createData(), q_reduced_home)).copy() for m in (reduced, loaded)]
    )
    drives = np.array(
        [
            robot.joint_drive(
                sc.robot, i, sc.friction.coulomb_nm, sc.friction.viscous_nm_s, sc.torque_limit_nm
            )
            for i in indices
        ]
    )
    coulomb, viscous, limits = drives[:, 0], drives[:, 1], drives[:, 2]
    fraction = sc.friction.feedforward_fraction
    return ArmPlant(
        joints=tuple(names),
        time_s=t,
        references=references,
        initial_rad=q_home + offsets,
        noise_q=noise_q,
        noise_v=noise_v,
        external_nm=external,
        pools=(pin.ModelPool(reduced, THREADS), pin.ModelPool(loaded, THREADS)),
        payload_step=sc.payload_physics_step,
        inertia_home=inertia_home,
        inertia0=inertia_home[0] / sc.inertia_mismatch,
        coulomb=coulomb,
        viscous=viscous,
        ff_coulomb=fraction * coulomb,
        ff_viscous=fraction * viscous,
        tau_max=limits,
        actuator=actuator(sc.actuator, h / substeps).packed(),
        focus=focus,
    )


@lru_cache(maxsize=16)
def _arm_plant_from_json(scenario_json: str) -> ArmPlant:
    return build_arm_plant(Scenario.model_validate_json(scenario_json))


def arm_plant_of(scenario: Scenario) -> ArmPlant:
    return _arm_plant_from_json(scenario.model_dump_json())


# -- the closed loop ------------------------------------------------------------------------


@dataclass(frozen=True)
class ArmRun:
    error_rad: np.ndarray  # (B, J, N) float32
    torque_nm: np.ndarray | None  # (B, J, N) float32
    torque_variation_nm: np.ndarray  # (B, J)
    saturated_steps: np.ndarray  # (B, J)
    fail_step: np.ndarray  # (B,), -1 where the run did not fail


def friction_step(
    v_free: np.ndarray, inertia: np.ndarray, h: float, coulomb: np.ndarray, viscous: np.ndarray
) -> np.ndarray:
    """Implicit eq. (27) per joint on the rigid-body velocity; sticks below breakaway."""
    impulse = inertia * v_free / h
    slip = (impulse - coulomb * np.sign(impulse)) / (inertia / h + viscous)
    return np.where(np.abs(impulse) <= coulomb, 0.0, slip)


def physics_step(
    plant: ArmPlant,
    q: np.ndarray,
    v: np.ndarray,
    link_nm: np.ndarray,
    i: int,
    h: float,
    accel: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """One physics step of (B, J) states: ABA for the batch, implicit friction, then q."""
    loaded = 1 if i >= plant.payload_step else 0
    pin.abaInParallel(THREADS, plant.pools[loaded], q.T, v.T, link_nm.T, accel)  # (nv, batch)
    v = friction_step(v + h * accel.T, plant.inertia_home[loaded], h, plant.coulomb, plant.viscous)
    return q + h * v, v


def run_arm(
    plant: ArmPlant,
    spec: ControllerSpec,
    params: np.ndarray,
    state: np.ndarray,
    scenario: Scenario,
    record_torque: bool = False,
    timings: dict[str, float] | None = None,
) -> ArmRun:
    """params (B, J, P), state (B, J, S): B closed loops of all moving joints.

    `timings`, when given, receives the seconds spent in the controllers (with the
    nominal model terms) and in the dynamics."""
    batch, joints = params.shape[0], params.shape[1]
    n, substeps, h = plant.time_s.size, scenario.physics_substeps, scenario.step_s
    h_p = h / substeps
    kernel_init, kernel_control = arm_kernels(spec)
    q = np.tile(plant.initial_rad, (batch, 1))
    v = np.zeros((batch, joints))
    x1, x2 = np.zeros((batch, joints)), np.zeros((batch, joints))
    tau = np.zeros((batch, joints))
    delay = scenario.control_delay_steps
    pending = np.zeros((delay + 1, batch, joints))  # ring of the commands not yet applied
    previous = np.zeros((batch, joints))
    tau_model = np.zeros((batch, joints))
    zeros = np.zeros((joints, batch), order="F")
    accel = np.zeros((joints, batch), order="F")
    error = np.full((batch, joints, n), np.nan, dtype=np.float32)
    torque = np.zeros((batch, joints, n), dtype=np.float32) if record_torque else None
    tv = np.zeros((batch, joints))
    saturated = np.zeros((batch, joints), dtype=np.int64)
    fail = np.full(batch, -1, dtype=np.int64)
    alive = np.ones(batch, dtype=bool)
    r = np.stack([ref.position for ref in plant.references])
    rd = np.stack([ref.velocity for ref in plant.references])
    rdd = np.stack([ref.acceleration for ref in plant.references])
    a = plant.actuator
    kernel_init(params, state, plant.initial_rad + plant.noise_q[:, 0])
    control_s = dynamics_s = 0.0
    for k in range(n):
        clock = time.perf_counter()
        y = q + plant.noise_q[:, k]
        vm = v + plant.noise_v[:, k]
        if spec.uses_model:  # C0 q' + G0 of the nominal model at the measured state
            nle = pin.rneaInParallel(THREADS, plant.pools[0], y.T, vm.T, zeros)
            tau_model = np.ascontiguousarray(np.reshape(nle, (joints, batch)).T)
        kernel_control(
            params,
            state,
            k * h,
            h,
            y,
            vm,
            r[:, k],
            rd[:, k],
            rdd[:, k],
            plant.inertia0,
            tau_model,
            plant.ff_coulomb,
            plant.ff_viscous,
            plant.tau_max,
            tau,
        )
        control_s += time.perf_counter() - clock
        if k > 0:
            tv += np.abs(tau - previous)
        previous[:] = tau
        saturated += np.abs(tau) >= plant.tau_max * (1.0 - 1e-12)
        error[alive, :, k] = (r[:, k] - q)[alive]
        if torque is not None:
            torque[:, :, k] = tau
        clock = time.perf_counter()
        pending[k % (delay + 1)] = tau
        applied = pending[(k + 1) % (delay + 1)]  # tau(k - delay), 0 before
        for j in range(substeps):
            i = k * substeps + j
            link, x1, x2 = actuator_step(a, x1, x2, applied)  # eq. (26)
            q, v = physics_step(plant, q, v, link - plant.external_nm[:, i], i, h_p, accel)
        dynamics_s += time.perf_counter() - clock
        cfg = scenario.metrics
        bad = alive & ~(
            np.all(np.abs(r[:, k] - q) <= cfg.divergence_error_rad, axis=1)
            & np.all(np.abs(v) <= cfg.divergence_velocity_rad_s, axis=1)
        )
        if bad.any():
            fail[bad] = k
            alive &= ~bad
            q[bad], v[bad], x1[bad], x2[bad] = plant.initial_rad, 0.0, 0.0, 0.0  # park it
    if timings is not None:
        timings["control_s"] = timings.get("control_s", 0.0) + control_s
        timings["dynamics_s"] = timings.get("dynamics_s", 0.0) + dynamics_s
    return ArmRun(error, torque, tv, saturated, fail)
