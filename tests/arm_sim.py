"""An independent simulation of a 6-axis arm (example-robot-data's UR5) for the
whole-arm identification tests: perturbed inertials, joint friction, a PD tracking a
multi-sine with the nominal model's gravity compensation, integrated by RK4 on pinocchio's
ABA (4 sub-steps per 1 ms control period, the torque held over the period), and the
logged angle and effort with sensor noise.

The friction is exact Coulomb, f_c sgn(q') with its jump at q' = 0, plus viscous and an
offset: not the identification's model of it smoothed or otherwise. Stiction is what the
fixed-step integrator makes of the jump: a joint whose torque at a reversal is below f_c
chatters about q' = 0 from one sub-step to the next (measured: |q'| below 0.003 rad/s
there), held within one sub-step's velocity change of rest."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from gaintune.ident.arm.base import standard_parameters
from gaintune.ident.arm.consistency import log_cholesky_of
from gaintune.ident.arm.identify import calibrated_model
from gaintune.ident.arm.records import ArmLog
from gaintune.sim.urdf import model_from_urdf

UR5_URDF = (
    Path(
        pin.__file__  # cmeel.prefix/lib/python3.11/site-packages/pinocchio/__init__.py
    ).parents[4]
    / "share/example-robot-data/robots/ur_description/urdf/ur5_robot.urdf"
)
STEP_S = 1e-3
SUBSTEPS = 4
COULOMB_NM = np.array([3.0, 3.5, 2.0, 1.0, 0.8, 0.5])
VISCOUS_NM_S = np.array([4.0, 5.0, 3.0, 1.2, 1.0, 0.6])
OFFSET_NM = np.array([0.4, -0.3, 0.2, 0.1, -0.1, 0.05])
KP = np.array([600.0, 600.0, 400.0, 100.0, 100.0, 60.0])
KD = np.array([60.0, 60.0, 40.0, 10.0, 10.0, 6.0])
TORQUE_NOISE_NM = 0.1
POSITION_NOISE_RAD = 5e-6


@dataclass(frozen=True)
class ArmRun:
    nominal: pin.Model  # the URDF's
    true: pin.Model  # the simulated arm's perturbed bodies
    friction: np.ndarray  # (3 n) coulomb, viscous, offset per joint
    log: ArmLog


def perturbed(model: pin.Model, seed: int, spread: float = 0.15) -> pin.Model:
    """The model with each body's log-Cholesky parameters moved by N(0, spread): still a
    physical body, with other mass, centre of mass and inertia (products included)."""
    rng = np.random.default_rng(seed)
    theta = standard_parameters(model)
    out = []
    for b in range(theta.size // 10):
        phi = log_cholesky_of(theta[10 * b : 10 * b + 10]) + rng.normal(0.0, spread, 10)
        out.append(pin.LogCholeskyParameters(phi).toDynamicParameters())
    return calibrated_model(model, np.concatenate(out))


def reference(t_s: np.ndarray, home: np.ndarray, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """(q_d, q_d') (N, n): per joint five sines between 0.1 and 1.2 Hz, random phases."""
    rng = np.random.default_rng(seed)
    n = home.size
    q = np.tile(home, (t_s.size, 1))
    v = np.zeros_like(q)
    for j in range(n):
        frequency_hz = rng.uniform(0.1, 1.2, 5)
        phase = rng.uniform(0.0, 2 * np.pi, 5)
        amplitude = 0.9 / (1.0 + 2.0 * np.pi * frequency_hz) * rng.uniform(0.6, 1.0, 5)
        for a, f, p in zip(amplitude, frequency_hz, phase, strict=True):
            w = 2 * np.pi * f
            q[:, j] += a * np.sin(w * t_s + p)
            v[:, j] += a * w * np.cos(w * t_s + p)
    return q, v


def _acceleration(
    model: pin.Model,
    data: pin.Data,
    q: np.ndarray,
    v: np.ndarray,
    tau: np.ndarray,
    friction: np.ndarray,
) -> np.ndarray:
    f = friction.reshape(-1, 3)
    resisting = f[:, 0] * np.sign(v) + f[:, 1] * v + f[:, 2]
    return np.array(pin.aba(model, data, q, v, tau - resisting))


def simulate_arm(duration_s: float = 20.0, seed: int = 7) -> ArmRun:
    """The logged run of the perturbed UR5 under PD tracking with gravity compensation."""
    nominal = model_from_urdf(UR5_URDF.read_bytes(), "ur5")
    true = perturbed(nominal, seed)
    friction = np.column_stack([COULOMB_NM, VISCOUS_NM_S, OFFSET_NM]).reshape(-1)
    rng = np.random.default_rng(seed + 1)
    steps = round(duration_s / STEP_S)
    t = np.arange(steps) * STEP_S
    home = np.array([0.0, -1.2, 1.3, -1.5, -1.5, 0.0])
    q_ref, v_ref = reference(t, home, seed)
    data_true, data_nominal = true.createData(), nominal.createData()
    q, v = q_ref[0].copy(), v_ref[0].copy()
    logged_q, logged_tau = np.empty((steps, 6)), np.empty((steps, 6))
    h = STEP_S / SUBSTEPS
    for k in range(steps):
        measured = q + rng.normal(0.0, POSITION_NOISE_RAD, 6)
        gravity = pin.computeGeneralizedGravity(nominal, data_nominal, measured)
        tau = gravity + KP * (q_ref[k] - measured) + KD * (v_ref[k] - v)
        logged_q[k], logged_tau[k] = measured, tau + rng.normal(0.0, TORQUE_NOISE_NM, 6)
        for _ in range(SUBSTEPS):
            k1v = _acceleration(true, data_true, q, v, tau, friction)
            k2v = _acceleration(true, data_true, q + 0.5 * h * v, v + 0.5 * h * k1v, tau, friction)
            v2 = v + 0.5 * h * k1v
            k3v = _acceleration(true, data_true, q + 0.5 * h * v2, v + 0.5 * h * k2v, tau, friction)
            v3 = v + 0.5 * h * k2v
            k4v = _acceleration(true, data_true, q + h * v3, v + h * k3v, tau, friction)
            v4 = v + h * k3v
            q = q + h / 6 * (v + 2 * v2 + 2 * v3 + v4)
            v = v + h / 6 * (k1v + 2 * k2v + 2 * k3v + k4v)
    joints = tuple(nominal.names[1:])
    return ArmRun(nominal, true, friction, ArmLog("simulated", joints, t, logged_q, logged_tau))
