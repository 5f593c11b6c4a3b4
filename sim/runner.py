"""Batched closed-loop simulation: `simulate(scenario, controller, gains)`.

`gains` holds B gain sets; the B closed loops run at once in the controller's compiled
kernel and come back as one `SimResult` (python-control style: a result object, and a
failed run is data, `success=False`, not an exception).
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import cache, lru_cache
from typing import Any

import numpy as np

from sim import robot, signals
from sim.actuators import actuator
from sim.controllers import ControllerSpec, get_controller
from sim.kernel import make_joint_kernel
from sim.metrics import MetricsOptions, tracking_metrics
from sim.objective import ObjectiveWeights, scenario_objective
from sim.scenario import Scenario

DEFAULT_WEIGHTS = ObjectiveWeights()


@dataclass(frozen=True)
class Plant:
    """Everything the kernel needs about one scenario, shared by all samples of a batch."""

    time_s: np.ndarray
    reference: signals.Reference  # absolute joint angle, rad
    noise_q: np.ndarray
    noise_v: np.ndarray
    external_nm: np.ndarray  # on the physics grid
    initial_rad: float  # home angle + the reference level before its start
    plant_inertia: np.ndarray  # (2,): before, after the payload
    plant_gravity: np.ndarray  # (2, table)
    nominal_gravity: np.ndarray
    gravity_start_rad: float
    gravity_step_rad: float
    payload_step: int
    inertia0: float
    ff_coulomb: float
    ff_viscous: float
    coulomb: float
    viscous: float
    tau_max: float
    actuator: np.ndarray

    @property
    def has_steps(self) -> bool:
        return bool(self.reference.edges)


@lru_cache(maxsize=64)
def _plant_from_json(scenario_json: str) -> Plant:
    return build_plant(Scenario.model_validate_json(scenario_json))


def plant_of(scenario: Scenario) -> Plant:
    """The plant of a scenario, cached per process by the scenario's content."""
    return _plant_from_json(scenario.model_dump_json())


def build_plant(sc: Scenario) -> Plant:
    h = sc.step_s
    n = sc.n_steps
    t = np.arange(n) * h
    index = robot.joint_index(sc.robot, sc.joint)
    home = robot.home_configuration(sc.robot, sc.home)
    home_j = float(home[index])
    home_key = tuple(float(x) for x in home)
    nominal = robot.cached_joint_dynamics(sc.robot, sc.joint, home_key, 0.0, "")
    loaded = nominal
    if sc.payload is not None:
        loaded = robot.cached_joint_dynamics(
            sc.robot, sc.joint, home_key, sc.payload.mass_kg, sc.payload.frame
        )
    ref = signals.reference_signal(sc.reference, t)
    reference = signals.Reference(
        ref.position + home_j,
        ref.velocity,
        ref.acceleration,
        ref.edges and [(a, b, lo + home_j, hi + home_j) for a, b, lo, hi in ref.edges],
    )
    noise_q, noise_v = np.zeros(n), np.zeros(n)
    if sc.noise is not None:
        q_rows, v_rows = signals.measurement_noise(
            sc.noise.seed, sc.noise.position_snr_db, sc.noise.velocity_snr_db, [ref.position], n
        )
        noise_q, noise_v = q_rows[0], v_rows[0]
    t_phys = np.arange(n * sc.physics_substeps) * (h / sc.physics_substeps)
    external = np.zeros_like(t_phys)
    if sc.external_disturbance is not None:
        d = sc.external_disturbance
        external = signals.external_disturbance(
            t_phys, d.sine_nm, d.triangle_nm, d.offset_nm, d.t0_s, d.t1_s
        )
    coulomb, viscous, tau_max = robot.joint_drive(
        sc.robot, index, sc.friction.coulomb_nm, sc.friction.viscous_nm_s, sc.torque_limit_nm
    )
    fraction = sc.friction.feedforward_fraction
    act = actuator(sc.actuator, h / sc.physics_substeps).packed()
    return Plant(
        time_s=t,
        reference=reference,
        noise_q=noise_q,
        noise_v=noise_v,
        external_nm=external,
        initial_rad=home_j + sc.reference.offset_rad,
        plant_inertia=np.array([nominal.inertia_kgm2, loaded.inertia_kgm2]),
        plant_gravity=np.stack([nominal.gravity_nm, loaded.gravity_nm]),
        nominal_gravity=nominal.gravity_nm,
        gravity_start_rad=nominal.q_start_rad,
        gravity_step_rad=nominal.dq_rad,
        payload_step=sc.payload_physics_step,
        inertia0=nominal.inertia_kgm2 / sc.inertia_mismatch,
        ff_coulomb=fraction * coulomb,
        ff_viscous=fraction * viscous,
        coulomb=coulomb,
        viscous=viscous,
        tau_max=float(tau_max),
        actuator=act,
    )


@cache
def kernel_for(controller: str) -> Any:
    spec = get_controller(controller)
    return make_joint_kernel(spec.name, spec.init, spec.step)


@dataclass(frozen=True)
class RawRun:
    """What the kernel wrote: errors (B, N), torques (B, N) if recorded, per-sample totals."""

    error_rad: np.ndarray
    torque_nm: np.ndarray | None
    torque_variation_nm: np.ndarray
    saturated_steps: np.ndarray
    fail_step: np.ndarray  # -1 where the run did not fail


def run_kernel(
    kernel: Any,
    params: np.ndarray,
    state: np.ndarray,
    scenario: Scenario,
    plant: Plant,
    record_torque: bool = False,
) -> RawRun:
    """Call a compiled joint kernel (see `sim.kernel`) on a plant; state is (B, S) scratch."""
    batch, n = params.shape[0], plant.time_s.size
    error = np.empty((batch, n), dtype=np.float32)
    torque = np.empty((batch, n if record_torque else 0), dtype=np.float32)
    tv = np.empty(batch)
    saturated = np.empty(batch, dtype=np.int64)
    fail_step = np.empty(batch, dtype=np.int64)
    cfg = scenario.metrics
    kernel(
        params,
        state,
        scenario.step_s,
        scenario.physics_substeps,
        plant.reference.position,
        plant.reference.velocity,
        plant.reference.acceleration,
        plant.noise_q,
        plant.noise_v,
        plant.external_nm,
        plant.initial_rad,
        plant.plant_inertia,
        plant.plant_gravity,
        plant.nominal_gravity,
        plant.gravity_start_rad,
        plant.gravity_step_rad,
        plant.payload_step,
        plant.inertia0,
        plant.ff_coulomb,
        plant.ff_viscous,
        plant.coulomb,
        plant.viscous,
        plant.tau_max,
        plant.actuator,
        scenario.control_delay_steps,
        cfg.divergence_error_rad,
        cfg.divergence_velocity_rad_s,
        error,
        torque,
        tv,
        saturated,
        fail_step,
    )
    return RawRun(error, torque if record_torque else None, tv, saturated, fail_step)


@dataclass
class SimResult:
    """B closed-loop runs of one scenario. Arrays are (B, N) with the batch axis first."""

    controller: str
    scenario: Scenario
    gains: np.ndarray
    time_s: np.ndarray
    reference_rad: np.ndarray
    error_rad: np.ndarray
    torque_nm: np.ndarray | None
    metrics: dict[str, np.ndarray]
    success: np.ndarray
    fail_time_s: np.ndarray
    objective: np.ndarray
    has_steps: bool = True  # the reference has step edges (step metrics are defined)
    message: list[str] = field(default_factory=list)
    joints: dict[str, SimResult] | None = None  # arm mode: every moving joint

    @property
    def position_rad(self) -> np.ndarray:
        return self.reference_rad[None, :] - self.error_rad

    def sample(self, i: int = 0) -> dict[str, Any]:
        """Metrics of sample i under the stable JSON key names (NaN becomes None)."""
        out: dict[str, Any] = {}
        for key, values in self.metrics.items():
            value = float(values[i])
            out[key] = value if np.isfinite(value) else None
        out["objective"] = float(self.objective[i])
        out["success"] = bool(self.success[i])
        return out

    def to_json(self, i: int = 0) -> str:
        return json.dumps(self.sample(i), indent=2)


def simulate(
    scenario: Scenario,
    controller: str | ControllerSpec,
    gains: Mapping[str, Any] | np.ndarray | None = None,
    *,
    record_torque: bool = False,
    weights: ObjectiveWeights = DEFAULT_WEIGHTS,
) -> SimResult:
    """Run B closed loops of `controller` on `scenario`, B = number of gain sets.

    Args:
        scenario: the validated scenario.
        controller: a registered name ("pid", "smc", "ladrc", "dosmc") or its spec.
        gains: (B, n_gains) in the controller's gain order, or a mapping name -> scalar or
            (B,) array; missing names take their defaults.
        record_torque: keep the commanded torque (B, N) for plots.
        weights: objective weights for `result.objective`.

    Example:
        >>> from sim.scenario import Scenario
        >>> r = simulate(Scenario(duration_s=1.0), "pid", {"kp": [200.0, 400.0]})
        >>> r.metrics["rise_time_s"].shape
        (2,)
    """
    spec = get_controller(controller) if isinstance(controller, str) else controller
    matrix = spec.gain_matrix(gains)
    if scenario.mode == "arm":
        return simulate_arm(scenario, spec, matrix, record_torque, weights)
    plant = plant_of(scenario)
    h = scenario.step_s
    params = np.ascontiguousarray(spec.prepare(spec.columns(matrix), h))
    state = np.zeros((matrix.shape[0], spec.state_size(params)))
    raw = run_kernel(kernel_for(spec.name), params, state, scenario, plant, record_torque)
    n = plant.time_s.size
    metrics = tracking_metrics(
        plant.time_s,
        plant.reference.position,
        raw.error_rad,
        plant.reference.edges,
        _options(scenario),
    )
    metrics["chattering_nm"] = raw.torque_variation_nm
    metrics["saturated_fraction"] = raw.saturated_steps / n
    success = raw.fail_step < 0
    fail_time = np.where(success, scenario.duration_s, raw.fail_step * h)
    for key in metrics:
        metrics[key] = np.where(success, metrics[key], np.nan)
    objective = scenario_objective(
        metrics, success, fail_time, scenario.duration_s, plant.has_steps, weights
    )
    messages = [
        "ok" if ok else f"diverged at t = {ft:.3f} s"
        for ok, ft in zip(success, fail_time, strict=True)
    ]
    return SimResult(
        spec.name,
        scenario,
        matrix,
        plant.time_s,
        plant.reference.position,
        raw.error_rad,
        raw.torque_nm,
        metrics,
        success,
        fail_time,
        objective,
        plant.has_steps,
        messages,
    )


def _options(scenario: Scenario) -> MetricsOptions:
    cfg = scenario.metrics
    return MetricsOptions(
        cfg.rise_limits, cfg.settling_band, cfg.steady_fraction, cfg.steady_after_s
    )


def arm_gains(
    scenario: Scenario, spec: ControllerSpec, matrix: np.ndarray, joints: tuple[str, ...]
) -> np.ndarray:
    """(B, J, n_gains): the simulated gains on every joint but those in `fixed_gains`."""
    gains = np.repeat(matrix[:, None, :], len(joints), axis=1)
    for name, fixed in scenario.fixed_gains.items():
        row = spec.gain_matrix({**spec.defaults(), **fixed})[0]
        gains[:, joints.index(name), :] = row
    return gains


def simulate_arm(
    scenario: Scenario,
    spec: ControllerSpec,
    matrix: np.ndarray,
    record_torque: bool,
    weights: ObjectiveWeights,
) -> SimResult:
    """Arm mode: every moving joint; the result is the scenario's `joint`, with the others
    in `joints`, and the objective is the mean J over the joints whose gains are simulated."""
    from sim.arm import arm_plant_of, run_arm

    plant = arm_plant_of(scenario)
    gains = arm_gains(scenario, spec, matrix, plant.joints)
    batch, joints = gains.shape[0], gains.shape[1]
    params = spec.prepare(spec.columns(gains.reshape(batch * joints, -1)), scenario.step_s)
    params = np.ascontiguousarray(params.reshape(batch, joints, -1))
    state = np.zeros((batch, joints, spec.state_size(params.reshape(batch * joints, -1))))
    raw = run_arm(plant, spec, params, state, scenario, record_torque)
    n = plant.time_s.size
    success = raw.fail_step < 0
    fail_time = np.where(success, scenario.duration_s, raw.fail_step * scenario.step_s)
    message = [
        "ok" if ok else f"diverged at t = {ft:.3f} s"
        for ok, ft in zip(success, fail_time, strict=True)
    ]
    per_joint: dict[str, SimResult] = {}
    for j, name in enumerate(plant.joints):
        ref = plant.references[j]
        metrics = tracking_metrics(
            plant.time_s, ref.position, raw.error_rad[:, j, :], ref.edges, _options(scenario)
        )
        metrics["chattering_nm"] = raw.torque_variation_nm[:, j]
        metrics["saturated_fraction"] = raw.saturated_steps[:, j] / n
        for key in metrics:
            metrics[key] = np.where(success, metrics[key], np.nan)
        objective = scenario_objective(
            metrics, success, fail_time, scenario.duration_s, bool(ref.edges), weights
        )
        torque = None if raw.torque_nm is None else raw.torque_nm[:, j, :]
        per_joint[name] = SimResult(
            spec.name,
            scenario,
            matrix,
            plant.time_s,
            ref.position,
            raw.error_rad[:, j, :],
            torque,
            metrics,
            success,
            fail_time,
            objective,
            bool(ref.edges),
            message,
        )
    tuned = [name for name in plant.joints if name not in scenario.fixed_gains] or list(
        plant.joints
    )
    overall = np.mean([per_joint[name].objective for name in tuned], axis=0)
    focus = per_joint[plant.joints[plant.focus]]
    return SimResult(
        spec.name,
        scenario,
        matrix,
        plant.time_s,
        focus.reference_rad,
        focus.error_rad,
        focus.torque_nm,
        focus.metrics,
        success,
        fail_time,
        overall,
        focus.has_steps,
        message,
        joints=per_joint,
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
