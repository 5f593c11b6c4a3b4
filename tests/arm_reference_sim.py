"""An independent simulation of example-robot-data's UR5 under this project's PID law, for
the whole-arm reference-log (output-error) tests: what a robot's log of its references
and measured angles would be, made without `gaintune.sim`.

The plant is pinocchio's `aba` under RK4 at 16 sub-steps per 1 ms control period (the
torque held over the period), with each joint's exact Coulomb friction f_c sgn(q') and
viscous friction inside the rigid body's dynamics, q'' = M^-1 (tau - nle - f), as on a
real arm, and the inertia scale as the scenario defines it: an armature of (scale - 1)
D_jj at home on every joint. The controller is `pid`'s law
(`gaintune/sim/controllers/pid.py`) written again here: kp e + I + kd D with D the
backward-Euler low-pass of q_d' - q', I the clamped integral of ki e frozen while the
output saturates the way the error pushes, the output saturated at the URDF's effort
limit; no friction feedforward. It reads the angle with the sensor's noise and the
reference's exact derivative, and starts at rest at the reference's first value with its
integral and filter at zero, as a log recorded from switching the controller on.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from gaintune.sim.urdf import model_from_urdf
from tests.arm_sim import UR5_URDF

STEP_S = 1e-3
# RK4 under sgn(q') friction chatters where a joint reverses, and through M^-1 every
# joint feels it: against the same run at 64 sub-steps (noise-free, 4 s) wrist_3_joint
# differs by 1.6e-5 rad RMS at 4 sub-steps and 3.8e-6 at 16 (the others 0.2-1.8e-6)
SUBSTEPS = 16
HOME_RAD = np.array([0.0, -1.2, 1.3, -1.5, -1.5, 0.0])
COULOMB_NM = np.array([3.0, 3.5, 2.0, 1.0, 0.8, 0.5])
VISCOUS_NM_S = np.array([4.0, 5.0, 3.0, 1.2, 1.0, 0.6])
INERTIA_SCALE = 1.3
KP = np.array([800.0, 800.0, 500.0, 80.0, 80.0, 40.0])
KI = np.array([400.0, 400.0, 250.0, 40.0, 40.0, 20.0])
KD = np.array([40.0, 40.0, 25.0, 4.0, 4.0, 2.0])
DERIVATIVE_FILTER_S = 0.002
I_CLAMP_NM = np.array([100.0, 100.0, 60.0, 20.0, 20.0, 20.0])
POSITION_NOISE_RAD = 2e-5  # about 70 dB of the references (the joint fit is tested at 60-80)
FADE_S = 0.5  # the reference's excursion fades in over this, so the arm starts at rest


@dataclass(frozen=True)
class ReferenceRun:
    joints: tuple[str, ...]
    time_s: np.ndarray  # (N,)
    position_rad: np.ndarray  # (N, 6) measured, with the noise
    reference_rad: np.ndarray  # (N, 6)


def gains() -> dict[str, dict[str, float]]:
    """Each joint's `pid` gains, as the base scenario's `fixed_gains`."""
    joints = model_from_urdf(UR5_URDF.read_bytes(), "ur5").names[1:]
    return {
        name: {
            "kp": float(KP[j]),
            "ki": float(KI[j]),
            "kd": float(KD[j]),
            "derivative_filter_s": DERIVATIVE_FILTER_S,
            "i_clamp_nm": float(I_CLAMP_NM[j]),
        }
        for j, name in enumerate(joints)
    }


def reference(t_s: np.ndarray, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """(q_d, q_d') (N, 6): per joint about home, four sines between 0.2 and 1.5 Hz with
    random phases, faded in by (1 - cos) over FADE_S; the derivative exact."""
    rng = np.random.default_rng(seed)
    fade = np.where(t_s < FADE_S, 0.5 * (1.0 - np.cos(np.pi * t_s / FADE_S)), 1.0)
    fade_rate = np.where(t_s < FADE_S, 0.5 * np.pi / FADE_S * np.sin(np.pi * t_s / FADE_S), 0.0)
    q = np.tile(HOME_RAD, (t_s.size, 1))
    v = np.zeros_like(q)
    for j in range(HOME_RAD.size):
        frequency_hz = rng.uniform(0.2, 1.5, 4)
        phase = rng.uniform(0.0, 2 * np.pi, 4)
        amplitude = 0.5 / (1.0 + 2.0 * np.pi * frequency_hz) * rng.uniform(0.6, 1.0, 4)
        for a, f, p in zip(amplitude, frequency_hz, phase, strict=True):
            w = 2 * np.pi * f
            wave = a * (np.sin(w * t_s + p) - np.sin(p))  # 0 at t = 0
            q[:, j] += fade * wave
            v[:, j] += fade_rate * wave + fade * a * w * np.cos(w * t_s + p)
    return q, v


def true_model(inertia_scale: float = INERTIA_SCALE) -> pin.Model:
    """The URDF's UR5 with the armature (scale - 1) D_jj at home on every joint."""
    model = model_from_urdf(UR5_URDF.read_bytes(), "ur5")
    mass = pin.crba(model, model.createData(), HOME_RAD)
    model.armature = model.armature + (inertia_scale - 1.0) * np.diag(mass).copy()
    return model


def _acceleration(
    model: pin.Model, data: pin.Data, q: np.ndarray, v: np.ndarray, tau: np.ndarray
) -> np.ndarray:
    """q'' under the torque and the friction, through the whole mass matrix."""
    friction = COULOMB_NM * np.sign(v) + VISCOUS_NM_S * v
    return np.array(pin.aba(model, data, q, v, tau - friction))


def _pid(
    error: np.ndarray,
    rate_error: np.ndarray,
    state: np.ndarray,
    limit_nm: np.ndarray,
    kp: np.ndarray,
) -> np.ndarray:
    """`pid`'s command; state [integral, derivative] (2, 6) updated in place."""
    alpha = STEP_S / (DERIVATIVE_FILTER_S + STEP_S)
    state[1] += alpha * (rate_error - state[1])
    held = state[0]
    integral = np.clip(held + KI * error * STEP_S, -I_CLAMP_NM, I_CLAMP_NM)
    unsaturated = kp * error + integral + KD * state[1]
    winding = (np.abs(unsaturated) > limit_nm) & (np.sign(unsaturated) == np.sign(error))
    state[0] = np.where(winding, held, integral)
    return np.clip(kp * error + state[0] + KD * state[1], -limit_nm, limit_nm)


def simulate_reference_run(
    duration_s: float = 4.0,
    seed: int = 5,
    inertia_scale: float = INERTIA_SCALE,
    kp_scale: float = 1.0,
) -> ReferenceRun:
    """The logged run of the perturbed UR5 tracking the faded multi-sine. `kp_scale`: the
    robot ran kp times this, not the gains that `gains()` gives."""
    model = true_model(inertia_scale)
    data = model.createData()
    rng = np.random.default_rng(seed + 1)
    steps = round(duration_s / STEP_S)
    t = np.arange(steps) * STEP_S
    q_ref, v_ref = reference(t, seed)
    q, v = q_ref[0].copy(), np.zeros(6)
    state = np.zeros((2, 6))
    limit_nm = np.asarray(model.effortLimit, dtype=float)
    logged = np.empty((steps, 6))
    h = STEP_S / SUBSTEPS
    for k in range(steps):
        measured = q + rng.normal(0.0, POSITION_NOISE_RAD, 6)
        logged[k] = measured
        tau = _pid(q_ref[k] - measured, v_ref[k] - v, state, limit_nm, kp_scale * KP)
        for _ in range(SUBSTEPS):
            k1 = _acceleration(model, data, q, v, tau)
            v2 = v + 0.5 * h * k1
            k2 = _acceleration(model, data, q + 0.5 * h * v, v2, tau)
            v3 = v + 0.5 * h * k2
            k3 = _acceleration(model, data, q + 0.5 * h * v2, v3, tau)
            v4 = v + h * k3
            k4 = _acceleration(model, data, q + h * v3, v4, tau)
            q = q + h / 6 * (v + 2 * v2 + 2 * v3 + v4)
            v = v + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return ReferenceRun(tuple(model.names[1:]), t, logged, q_ref)


def write_reference_csv(path: Path, run: ReferenceRun) -> Path:
    """The run as `identify --arm LOG --scenario` reads it: t, <joint>.q, <joint>.r."""
    with open(path, "w", newline="") as f:
        out = csv.writer(f)
        out.writerow(["t"] + [f"{j}.{kind}" for j in run.joints for kind in ("q", "r")])
        for k, t in enumerate(run.time_s):
            row = [repr(float(t))]
            for j in range(len(run.joints)):
                row += [repr(float(run.position_rad[k, j])), repr(float(run.reference_rad[k, j]))]
            out.writerow(row)
    return path


def base_scenario(urdf: Path = UR5_URDF) -> dict[str, object]:
    """The arm-mode base scenario of the run: the URDF (no friction in it), the home, the
    gains per joint, the actuator ideal, no friction feedforward."""
    return {
        "name": "ur5_arm",
        "robot": {"urdf": str(urdf)},
        "mode": "arm",
        "joint": "shoulder_pan_joint",
        "home": [float(x) for x in HOME_RAD],
        "actuator": "ideal",
        "friction": {"feedforward_fraction": 0.0},
        "fixed_gains": gains(),
    }
