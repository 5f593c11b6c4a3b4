"""The plant of a scenario, assembled from parts that joint mode and arm mode share.

`plant_inputs` builds, for the moving joints of either mode, every part that is not the
rigid body: the references, the measurement noise and the encoder's resolution, the
external torques on the physics grid, each joint's drive (friction of eq. (27), torque
limit on the command or at the link, friction feedforward), the controllers' nominal
inertia, the actuator of eq. (26) and its gain error, the payload instant and the command
delay. The rigid body is the mode's own: `JointPlant` (the paper's single joint,
D_jj and a gravity table) here, `ArmPlant` (pinocchio's multibody dynamics) in `sim.arm`.

Adding a plant effect: its scenario field (`sim/scenario.py`), its part here, and where
the closed loop applies it: a signal in `sim/signals.py` (an external torque), or a step
of the shared control stage in `sim/control_stage.py` (a measurement or command effect), which
joint and arm mode both run.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from gaintune.sim import robot, signals
from gaintune.sim.actuators import ActuatorCoefficients, actuator
from gaintune.sim.scenario import Scenario


@dataclass(frozen=True, kw_only=True)
class PlantInputs:
    """Everything about a scenario's plant but the rigid body, per moving joint (J)."""

    joints: tuple[str, ...]
    time_s: np.ndarray  # (N,) control instants
    step_s: float
    substeps: int  # physics steps per control step
    references: tuple[signals.Reference, ...]  # absolute joint angles
    initial_rad: np.ndarray  # (J,) home + the reference's level before its start
    # (J,) each of the state a run starts in (`sim.scenario.InitialState`): the joint's
    # velocity, the command the controller was applying (NaN: at rest) and the
    # actuator's two states delivering it
    initial_velocity_rad_s: np.ndarray
    initial_command_nm: np.ndarray
    initial_x1: np.ndarray
    initial_x2: np.ndarray
    noise_q: np.ndarray  # (J, N)
    noise_v: np.ndarray  # (J, N)
    external_nm: np.ndarray  # (J, N * substeps): d1 of eq. (28) on the scenario's joint
    coulomb_nm: np.ndarray  # (J,) friction of eq. (27)
    viscous_nm_s: np.ndarray
    ff_coulomb_nm: np.ndarray  # (J,) the controllers' friction feedforward
    ff_viscous_nm_s: np.ndarray
    tau_max_nm: np.ndarray  # (J,) the limit of the controllers' command
    actuator_gain: float  # scale on the torque the actuator delivers
    encoder_step_rad: float  # one count of the position measurement; 0: exact
    backlash_rad: float  # the gap between the joint and its encoder; 0: none
    inertia0_kgm2: np.ndarray  # (J,) the controllers' nominal D, mismatch applied
    actuator: np.ndarray  # packed `ActuatorCoefficients` of one physics step
    payload_step: int  # first physics step that carries the payload
    delay_steps: int  # control periods between command and actuator
    focus: int  # index of the scenario's `joint` among the moving joints


def plant_inputs(
    sc: Scenario,
    names: Sequence[str],
    indices: Sequence[int],
    home_rad: np.ndarray,
    nominal_inertia_kgm2: np.ndarray,
) -> PlantInputs:
    """The shared parts for the moving joints `names` (0-based actuated `indices`, home
    angles `home_rad`, nominal inertias at home)."""
    h, n, substeps = sc.step_s, sc.n_steps, sc.physics_substeps
    t = np.arange(n) * h
    specs = [sc.references.get(name, sc.reference) for name in names]
    relative = [signals.reference_signal(spec, t) for spec in specs]
    references = tuple(_absolute(r, home_rad[j]) for j, r in enumerate(relative))
    noise_q, noise_v = _noise(sc, relative, n)
    focus = list(names).index(robot.joint_name(sc.robot, sc.joint))
    drives = np.array(
        [
            robot.joint_drive(
                sc.robot, i, sc.friction.coulomb_nm, sc.friction.viscous_nm_s, sc.torque_limit_nm
            )
            for i in indices
        ],
        dtype=float,
    ).reshape(len(names), 3)
    coulomb, viscous = drives[:, 0], drives[:, 1]
    fraction = sc.friction.feedforward_fraction
    coefficients = actuator(sc.actuator, h / substeps)
    tau_max = drives[:, 2] / _command_limit_divisor(sc, coefficients.dc_gain)
    start = initial_state(sc, [spec.offset_rad for spec in specs], coefficients)
    return PlantInputs(
        joints=tuple(names),
        time_s=t,
        step_s=h,
        substeps=substeps,
        references=references,
        initial_rad=np.asarray(home_rad, dtype=float) + start[0],
        initial_velocity_rad_s=start[1],
        initial_command_nm=start[2],
        initial_x1=start[3],
        initial_x2=start[4],
        noise_q=noise_q,
        noise_v=noise_v,
        external_nm=_external_torques(sc, len(names), focus),
        coulomb_nm=coulomb,
        viscous_nm_s=viscous,
        ff_coulomb_nm=fraction * coulomb,
        ff_viscous_nm_s=fraction * viscous,
        tau_max_nm=tau_max,
        actuator_gain=sc.actuator_gain,
        encoder_step_rad=sc.encoder_step_rad,
        backlash_rad=sc.backlash_rad,
        inertia0_kgm2=np.asarray(nominal_inertia_kgm2, dtype=float) / sc.inertia_mismatch,
        actuator=coefficients.packed(),
        payload_step=sc.payload_physics_step,
        delay_steps=sc.control_delay_steps,
        focus=focus,
    )


def initial_state(
    sc: Scenario, levels_rad: list[float], coefficients: ActuatorCoefficients
) -> np.ndarray:
    """(5, J): angle relative to home, velocity, command (NaN: at rest) and the actuator's
    states x1, x2 at the start of a run. A running actuator has held the command's
    delivered value (times its gain error) long enough to be at its steady state,
    x = (I - A)^-1 B u of the discrete step."""
    start = np.zeros((5, len(levels_rad)))
    start[0] = levels_rad
    start[2] = np.nan
    initial = sc.initial_state
    if initial is None:  # at rest at the reference's level
        return start
    if initial.angle_rad is not None:
        start[0] = initial.angle_rad
    start[1] = initial.velocity_rad_s
    if initial.command_nm is not None:
        start[2] = initial.command_nm
        start[3:] = initial_actuator_state(sc, coefficients)[:, None]
    return start


def initial_actuator_state(sc: Scenario, coefficients: ActuatorCoefficients) -> np.ndarray:
    """(2,) the actuator's states x1, x2 at the start of a run: 0 at rest; for a running
    start, at the steady state of delivering the initial command times the gain error,
    plus the ringing the start gives (x1 by `ringing_nm`, x1' = x2 by w times
    `ringing_quadrature_nm`; an ideal actuator has none)."""
    initial = sc.initial_state
    if initial is None or initial.command_nm is None:
        return np.zeros(2)
    delivered = sc.actuator_gain * initial.command_nm
    steady = np.linalg.solve(np.eye(2) - coefficients.A, coefficients.B) * delivered
    if not coefficients.rings:  # the ideal actuator (the scenario refuses a ringing one)
        return np.asarray(steady)
    resonance = coefficients.resonance_rad_s
    ringing = np.array([initial.ringing_nm, resonance * initial.ringing_quadrature_nm])
    return np.asarray(steady + ringing)


def _absolute(reference: signals.Reference, home_rad: float) -> signals.Reference:
    """A reference relative to home, as absolute joint angles."""
    return signals.Reference(
        reference.position + home_rad,
        reference.velocity,
        reference.acceleration,
        [(a, b, lo + home_rad, hi + home_rad) for a, b, lo, hi in reference.edges],
        reference.goal,
    )


def _noise(
    sc: Scenario, relative: list[signals.Reference], n: int
) -> tuple[np.ndarray, np.ndarray]:
    """The position and velocity noise of every moving joint, (J, N) each (zeros without
    a noise spec), scaled to each joint's own reference."""
    if sc.noise is None:
        return np.zeros((len(relative), n)), np.zeros((len(relative), n))
    return signals.measurement_noise(
        sc.noise.seed,
        sc.noise.position_snr_db,
        sc.noise.velocity_snr_db,
        [r.position for r in relative],
        n,
    )


def _external_torques(sc: Scenario, joints: int, focus: int) -> np.ndarray:
    """The external disturbance on the physics grid, (J, N x substeps): on the scenario's
    own joint only, each physics step's value at its midpoint (the physics holds it over
    the step: the midpoint makes that second order in the step, the start first)."""
    n, substeps = sc.n_steps, sc.physics_substeps
    external = np.zeros((joints, n * substeps))
    if sc.external_disturbance is not None:
        d = sc.external_disturbance
        h_p = sc.step_s / substeps
        t_phys = (np.arange(n * substeps) + 0.5) * h_p
        external[focus] = signals.external_disturbance(
            t_phys,
            sine_nm=d.sine_nm,
            triangle_nm=d.triangle_nm,
            offset_nm=d.offset_nm,
            t0_s=d.t0_s,
            t1_s=d.t1_s,
        )
    return external


def _command_limit_divisor(sc: Scenario, dc_gain: float) -> float:
    # a rated torque at the link is a command limit of that over the actuator's DC gain
    return dc_gain if sc.torque_limit_at == "link" else 1.0


def command_torque_limit_nm(sc: Scenario, joint: str | int) -> float:
    """The limit (Nm, symmetric) on one joint's torque command, as `plant_inputs` sets it:
    the scenario's `torque_limit_nm` or the robot's rated torque, over the actuator's DC
    gain when the limit holds at the link."""
    index = robot.joint_index(sc.robot, joint)
    rated = robot.joint_drive(sc.robot, index, 0.0, 0.0, sc.torque_limit_nm)[2]
    dc_gain = actuator(sc.actuator, sc.step_s / sc.physics_substeps).dc_gain
    return float(rated / _command_limit_divisor(sc, dc_gain))


@dataclass(frozen=True, kw_only=True)
class JointPlant:
    """The paper's setup: one joint moves, the others are held (`sim.robot`).

    D_jj and G_j(q_j) before and after the payload; the controllers' C0 q' + G0 is the
    nominal gravity table at the measured angle.
    """

    inputs: PlantInputs  # J = 1
    inertia_kgm2: np.ndarray  # (2,): before, after the payload
    gravity_nm: np.ndarray  # (2, table)
    nominal_gravity_nm: np.ndarray  # (table,)
    gravity_start_rad: float
    gravity_step_rad: float

    @property
    def reference(self) -> signals.Reference:
        return self.inputs.references[0]


@dataclass(frozen=True)
class RigidBody:
    """The moving joint's D_jj and G_j(q_j) before and after the scenario's payload, with
    the plant's inertia error (`inertia_scale`), and the model's own (the nominal)."""

    inertia_kgm2: np.ndarray  # (2,)
    gravity_nm: np.ndarray  # (2, table)
    nominal: robot.JointDynamics


def rigid_body(sc: Scenario, home: np.ndarray) -> RigidBody:
    """The joint's rigid body in scenario `sc`, the arm held at `home`."""
    home_key = tuple(float(x) for x in home)
    nominal = robot.cached_joint_dynamics(sc.robot, sc.joint, home_key, 0.0, "")
    loaded = nominal
    if sc.payload is not None:
        loaded = robot.cached_joint_dynamics(
            sc.robot, sc.joint, home_key, sc.payload.mass_kg, sc.payload.frame
        )
    # the plant's inertia error: the controllers' nominal (in `inputs`) stays the model's
    excess = (sc.inertia_scale - 1.0) * nominal.inertia_kgm2
    return RigidBody(
        np.array([nominal.inertia_kgm2, loaded.inertia_kgm2]) + excess,
        np.stack([nominal.gravity_nm, loaded.gravity_nm]),
        nominal,
    )


def build_joint_plant(sc: Scenario) -> JointPlant:
    model, _ = robot.load_model(sc.robot)
    jid = robot.joint_id(model, sc.joint)
    home = robot.home_configuration(sc.robot, sc.home)
    body = rigid_body(sc, home)
    nominal = body.nominal
    inputs = plant_inputs(
        sc,
        [str(model.names[jid])],
        [jid - 1],
        np.array([home[model.joints[jid].idx_q]]),
        np.array([nominal.inertia_kgm2]),
    )
    return JointPlant(
        inputs=inputs,
        inertia_kgm2=body.inertia_kgm2,
        gravity_nm=body.gravity_nm,
        nominal_gravity_nm=nominal.gravity_nm,
        gravity_start_rad=nominal.q_start_rad,
        gravity_step_rad=nominal.dq_rad,
    )


_JOINT_PLANTS: OrderedDict[str, JointPlant] = OrderedDict()
JOINT_PLANTS_KEPT = 64  # the most recently used, per process


def joint_plant_of(scenario: Scenario) -> JointPlant:
    """The joint plant of a scenario, cached per process by the scenario's content (its
    JSON), built from the scenario itself: an identification's every candidate is a new
    scenario, and parsing its JSON back cost as much as writing it."""
    key = scenario.model_dump_json()
    plant = _JOINT_PLANTS.get(key)
    if plant is None:
        plant = _JOINT_PLANTS[key] = build_joint_plant(scenario)
        while len(_JOINT_PLANTS) > JOINT_PLANTS_KEPT:
            _JOINT_PLANTS.popitem(last=False)
    else:
        _JOINT_PLANTS.move_to_end(key)
    return plant
