"""The joint kernel against a hand-written loop doing the same arithmetic (its roofline).

    python -m benchmarks.kernel_roofline [--json] [--controllers dosmc pid]
        [--batch 4096] [--seconds 4] [--repeats 5]

The reference is a plain numba loop per controller, kept here and not in the package: per
chunk of LANES lanes, time outside and lanes inside as in the kernel, but with every lane's
state in one local block at constant row offsets, the chunk-shared values (reference,
noise, hold flags, the observer's Phi and Gamma, DOSMC's gamma) as scalars, one fused lane
loop for the law, torque accounting, metric accumulators and command (a loop of its own
for the delay ring, only with a delay), one for the physics and the bounds, conditional
updates as selects, and the table lookups as one loop of int32 indices and fractions plus
one loop of loads. Per lane and step it does the kernel's arithmetic, in
the kernel's order: the scalar laws it cannot differ in (`fhan`, `link_step`,
`actuator_step`, `sim.vector_math.exp`, the divergence test) are the package's own, inlined;
the observer, the laws' bodies, the interpolation and the metric updates are written out.
Neither computes what a law does not use: the nominal G0 of a controller without a
model (the kernel skips it since 2026-12-25, `uses_model`).

Both run the paper's nominal square wave (4 s at 1 kHz, one physics sub-step, noise on, no
recording) on B samples of distinct gains, over `sim.parallel`'s threads, alternately in
one process, best of `--repeats`. The reference's metrics are compared with the kernel's
on the same inputs (lane by lane: exactly equal, and the largest relative difference).
Flops per lane-step are counted from the reference's source (a division, sqrt or exp
counts as one).
"""

from __future__ import annotations

import argparse
import json
import math
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, NamedTuple

import numba as nb
import numpy as np

from gaintune.sim import vector_math
from gaintune.sim.blocks import prepare_run
from gaintune.sim.compiling import bind
from gaintune.sim.control_stage import LANE, run_over_chunks
from gaintune.sim.controllers import get_controller
from gaintune.sim.controllers._laws import (
    clip,
    fhan,
    friction_feedforward,
    saturate,
    sign,
    switching,
)
from gaintune.sim.controllers.dosmc import weighting
from gaintune.sim.kernel import (
    compiled_actuator_step,
    compiled_drive_ripple,
    compiled_first_failure,
    compiled_link_step,
    compiled_parked,
    compiled_within_bounds,
)
from gaintune.sim.lanes import LANES
from gaintune.sim.metrics import ACCUMULATORS, HOLD_FIGURES
from gaintune.sim.parallel import over_chunks
from gaintune.sim.physics import link_coefficients
from gaintune.sim.plant import JointPlant, joint_plant_of
from gaintune.sim.plant_rows import rows_of
from gaintune.sim.runner import joint_body, kernel_for, lane_plants
from gaintune.sim.runtime import configure_process
from gaintune.sim.scenario import Scenario, load_scenario

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "studies" / "scenarios" / "paper_nominal_square.yaml"
CONTROLLERS = ("dosmc", "pid", "ladrc", "smc", "ros2_pid")
# the per-lane outputs compared: run-wide accumulators, the failure step, hold figures
RUN_OUTPUTS = ("sum_sq", "variation", "saturated")
FIGURES = ("rise", "overshoot", "settling", "steady_mean", "steady_max")

# Flops per lane and control step, an estimate counted by hand from the reference's source
# (one physics sub-step; an add, multiply, division, sqrt, exp or floor counts one, a
# comparison, select, sign, abs or conversion none; a loop-invariant one is not counted).
# Every controller: sense 1, gravity lookup 14 (midpoint 2, index and fraction 8, lerp 4),
# actuator 20, net and ripple torques 3, `link_step` 91 (its two pairs of viscous
# integrals 50), the drive's ripple 12 (a sqrt), the band's phase 96 (two divisions, the
# sine and cosine fits 16, the settling 21 with its ten squarings) and its merge into
# `link_step`'s rest of the step 8, metrics 12, bounds 1, actuator gain 1; with a model,
# the G0 lookup 12.
COMMON_FLOPS = 1 + 14 + 20 + 3 + 91 + 12 + 96 + 8 + 12 + 1 + 1
MODEL_FLOPS = 12
# DOSMC: fhan 33 (1 sqrt, 1 division), TD 4, observer correction 9, errors and surface 4,
# regularisation 7 (1 exp), bound 7, feedforward 3, law 12, u 3, observer prediction 24.
# PID: error 1, velocity 1, derivative filter 4, feedforward 3, integral 3, output 12.
# LADRC: observer correction 7, b0 1 (a division), u0 8, feedforward 3, output 3 (a
# division), u 2, observer prediction 15. SMC: errors 2, surface 2, reaching 1, law 5,
# feedforward 3, output 4. ros2_pid: errors 2, command 4, the three integral increments 8,
# their tests 2, the integral 1.
LAW_FLOPS = {
    "dosmc": 33 + 4 + 9 + 4 + 7 + 7 + 3 + 12 + 3 + 24,
    "pid": 1 + 1 + 4 + 3 + 3 + 12,
    "ladrc": 7 + 1 + 8 + 3 + 3 + 2 + 15,
    "smc": 2 + 2 + 1 + 5 + 3 + 4,
    "ros2_pid": 2 + 4 + 8 + 2 + 1,
}


def scenario(seconds: float) -> Scenario:
    return load_scenario(SCENARIO).replace(duration_s=seconds, physics_substeps=1)


class SharedBody(NamedTuple):
    """The reference's plant: one for every lane, its values as scalars."""

    link: np.ndarray  # (2, 5) `link_coefficients` before, after the payload
    gravity: np.ndarray  # (2 * table,)
    nominal_gravity: np.ndarray
    gravity_start_rad: float
    gravity_step_rad: float
    coulomb_nm: float
    external_nm: np.ndarray
    actuator: np.ndarray
    substeps: int
    payload_step: int
    error_limit_rad: float
    velocity_limit_rad_s: float


def shared_body(plant: JointPlant, sc: Scenario) -> SharedBody:
    inputs, cfg = plant.inputs, sc.metrics
    h_p = sc.step_s / inputs.substeps
    viscous = float(inputs.viscous_nm_s[0])
    return SharedBody(
        link=np.stack([link_coefficients(d, viscous, h_p) for d in plant.inertia_kgm2]),
        gravity=plant.gravity_nm.ravel(),
        nominal_gravity=plant.nominal_gravity_nm,
        gravity_start_rad=plant.gravity_start_rad,
        gravity_step_rad=plant.gravity_step_rad,
        coulomb_nm=float(inputs.coulomb_nm[0]),
        external_nm=inputs.external_nm[0],
        actuator=inputs.actuator,
        substeps=inputs.substeps,
        payload_step=inputs.payload_step,
        error_limit_rad=cfg.divergence_error_rad,
        velocity_limit_rad_s=cfg.divergence_velocity_rad_s,
    )


def distinct_gains(name: str, batch: int, *, seed: int = 0) -> np.ndarray:
    """`batch` gain sets of a controller, each tuned gain its default scaled by a seeded
    factor in [0.8, 1.25] (the reference loop's samples; tests/test_plant_lanes' too)."""
    spec = get_controller(name)
    rng = np.random.default_rng(seed)
    gains = np.tile([g.default for g in spec.gains], (batch, 1))
    tuned = [j for j, g in enumerate(spec.gains) if g.tune]
    gains[:, tuned] *= rng.uniform(0.8, 1.25, (batch, len(tuned)))
    return gains


jit = nb.njit(nogil=True, error_model="numpy", cache=False)
inline = nb.njit(nogil=True, error_model="numpy", inline="always")


@inline
def lookup_index(q: float, start: float, step: float, n: int, per_n: float) -> tuple[Any, float]:
    """Index and fraction of the interpolation of a periodic table (the kernel's wrap)."""
    x = (q - start) / step
    i0 = np.floor(x)
    wrapped = i0 - n * np.floor(i0 * per_n)
    wrapped = wrapped if (wrapped >= 0.0 and wrapped < n) else 0.0
    return np.int32(wrapped), x - i0


@inline
def lookup(table: np.ndarray, base: int, n: int, i: int, frac: float) -> float:
    following = i + 1
    following = following if following < n else 0
    return (1.0 - frac) * table[base + i] + frac * table[base + following]


@inline
def fold_metrics(
    acc: np.ndarray,
    b: int,
    k: int,
    tau: float,
    tau_max: float,
    error: float,
    x: float,
    stepping: bool,
    windowed: bool,
    low: float,
    high: float,
    band: float,
) -> None:
    """`sim.metrics.account_torque` and `track` of one lane, every update a select."""
    step_k = float(k)
    variation = acc[8 * LANES + b] + abs(tau - acc[9 * LANES + b])
    acc[8 * LANES + b] = variation if k > 0 else acc[8 * LANES + b]
    acc[9 * LANES + b] = tau
    acc[10 * LANES + b] += 1.0 if abs(tau) >= tau_max * (1.0 - 1e-12) else 0.0
    acc[7 * LANES + b] += error * error
    i_low, i_high, x_max = acc[0 * LANES + b], acc[1 * LANES + b], acc[2 * LANES + b]
    up_low = step_k if (i_low < 0.0 and x >= low) else i_low
    up_high = step_k if (i_high < 0.0 and x >= high) else i_high
    up_max = x if x > x_max else x_max
    up_out = step_k if abs(x - 1.0) >= band else acc[3 * LANES + b]
    up_finite = 1.0 if (acc[4 * LANES + b] > 0.0 and np.isfinite(x)) else 0.0
    acc[0 * LANES + b] = up_low if stepping else i_low
    acc[1 * LANES + b] = up_high if stepping else i_high
    acc[2 * LANES + b] = up_max if stepping else x_max
    acc[3 * LANES + b] = up_out if stepping else acc[3 * LANES + b]
    acc[4 * LANES + b] = up_finite if stepping else acc[4 * LANES + b]
    magnitude = abs(error)
    worst = acc[6 * LANES + b]
    acc[5 * LANES + b] += magnitude if windowed else 0.0
    acc[6 * LANES + b] = magnitude if (windowed and magnitude > worst) else worst


@inline
def open_hold(acc: np.ndarray, b: int) -> None:
    acc[0 * LANES + b], acc[1 * LANES + b], acc[2 * LANES + b], acc[3 * LANES + b] = (
        -1.0,
        -1.0,
        -np.inf,
        -1.0,
    )
    acc[4 * LANES + b], acc[5 * LANES + b], acc[6 * LANES + b] = 1.0, 0.0, 0.0


@inline
def close_hold(
    acc: np.ndarray,
    out: np.ndarray,
    e: int,
    t: np.ndarray,
    start: int,
    end: int,
    with_steps: bool,
    window_steps: int,
) -> None:
    for b in range(LANES):
        rise = overshoot = settling = np.nan
        if with_steps and acc[4 * LANES + b] > 0.0:
            i_low, i_high = int(acc[0 * LANES + b]), int(acc[1 * LANES + b])
            if i_high >= 0:
                rise = t[i_high] - t[i_low]
            overshoot = max(acc[2 * LANES + b] - 1.0, 0.0) * 100.0
            last_out = int(acc[3 * LANES + b])
            settled = last_out + 1 if last_out >= 0 else start
            if settled < end:
                settling = t[settled] - t[start]
        out[e, 0, b], out[e, 1, b], out[e, 2, b] = rise, overshoot, settling
        out[e, 3, b] = acc[5 * LANES + b] / window_steps
        out[e, 4, b] = acc[6 * LANES + b]
        open_hold(acc, b)


class Inputs:
    """What both loops read, from the project's own set-up of the same run."""

    def __init__(self, name: str, batch: int, seconds: float) -> None:
        self.spec = get_controller(name)
        sc = scenario(seconds)
        plant = joint_plant_of(sc)
        inputs = plant.inputs
        self.run = prepare_run(
            self.spec,
            distinct_gains(name, batch)[:, None, :],
            sc,
            inputs,
            np.zeros(0, dtype=np.int64),
        )
        self.step_s = sc.step_s
        rows, of_sample = rows_of(plant), np.zeros(batch, dtype=np.int64)
        lanes = lane_plants(plant, rows, of_sample, self.run.plan)
        self.body = joint_body(plant, sc, rows=rows, lanes=lanes)
        self.plant = plant
        self.shared_body = shared_body(plant, sc)
        self.n_steps = sc.n_steps
        self.batch = batch
        d = self.run.drives
        if not np.isnan(inputs.initial_command_nm[0]) or d.encoder_step_rad[0] > 0.0:
            raise SystemExit("the reference loop starts at rest and reads an exact encoder")
        self.params = self.run.blocks.params  # (chunks, rows * LANES)

    def project(self) -> np.ndarray:
        """Run the project's kernel on fresh blocks (the work block as prepared: it holds
        each lane's drive and start); its work block (chunks, rows, LANES)."""
        b = self.run.blocks
        blocks = b._replace(
            state=np.zeros_like(b.state), buffer=np.zeros_like(b.buffer), work=b.work.copy()
        )
        run_over_chunks(kernel_for(self.spec), blocks, *self.run.inputs(self.step_s), self.body)
        return blocks.work.reshape(blocks.work.shape[0], -1, LANES)

    def scalars(self) -> tuple[Any, ...]:
        inputs = self.plant.inputs
        s, h, d, lim, rows = (
            self.run.signals,
            self.run.holds,
            self.run.drives,
            self.run.limits,
            self.run.rows,
        )
        return (
            s.r[0],
            s.rd[0],
            s.rdd[0],
            s.noise_q[0],
            s.noise_v[0],
            float(inputs.initial_rad[0]),
            float(inputs.initial_velocity_rad_s[0]),
            float(inputs.initial_x1[0]),
            float(inputs.initial_x2[0]),
            h.of_step[0],
            h.windowed[0],
            h.closing[0],
            h.start[0],
            h.end[0],
            h.before[0],
            h.after[0],
            h.window_steps[0],
            bool(h.with_steps[0]),
            h.time_s,
            lim.rise_low,
            lim.rise_high,
            lim.settling_band,
            float(inputs.inertia0_kgm2[0]),
            float(inputs.ff_coulomb_nm[0]),
            float(inputs.ff_viscous_nm_s[0]),
            float(d.tau_max_nm[0]),
            float(inputs.actuator_gain),
            rows.depth,
            self.step_s,
        )


# bound per controller (`reference_for`), as `sim.control_stage.bind` does for the kernel
law: Any = None
law_rows: Any = None
law_init: Any = None
law_shared: Any = None

# The rows of a chunk's one local block (rows, LANES): the metric accumulators (`ACC`
# order), the plant's lanes, the interpolation fractions, the law's state; the delay ring
# and the law's window, whose rows change with the step, in a second block. One block
# with rows at constant offsets: LLVM then proves that the stores of a lane loop do not
# overlap (separate arrays, or a row chosen at run time, need a runtime check each, and
# past eight of them it does not vectorise).
Q, V, X1, X2, FAIL, APPLIED, MODEL, GRAVITY, G_FRAC, M_FRAC = range(11 * LANES, 21 * LANES, LANES)
TAU = 21 * LANES
LAW = 22 * LANES  # the law's state rows
RING = 29 * LANES  # the rows of x


def _reference(
    params: np.ndarray,
    out_run: np.ndarray,
    out_holds: np.ndarray,
    r: np.ndarray,
    rd: np.ndarray,
    rdd: np.ndarray,
    noise_q: np.ndarray,
    noise_v: np.ndarray,
    q0: float,
    v0: float,
    x10: float,
    x20: float,
    of_step: np.ndarray,
    windowed_k: np.ndarray,
    closing: np.ndarray,
    h_start: np.ndarray,
    h_end: np.ndarray,
    h_before: np.ndarray,
    h_after: np.ndarray,
    h_window: np.ndarray,
    with_steps: bool,
    t_s: np.ndarray,
    low: float,
    high: float,
    band: float,
    inertia: float,
    ff_c: float,
    ff_v: float,
    tau_max: float,
    gain: float,
    depth: int,
    h: float,
    body: SharedBody,
    uses_model: bool,
) -> None:
    """The closed loop of a range of chunks; per lane: (sum e^2, variation, steps at the
    limit, failure step) into out_run (chunks, 4, LANES), the hold figures into
    out_holds (chunks, holds, 5, LANES)."""
    n_steps = r.shape[0]
    substeps = body.substeps
    h_p = h / substeps
    grav, nominal = body.gravity, body.nominal_gravity
    n = nominal.size
    per_n = 1.0 / n
    start_rad, step_rad = body.gravity_start_rad, body.gravity_step_rad
    act, external = body.actuator, body.external_nm
    window = depth * LANES
    x = np.zeros(RING)
    ring = np.zeros(window + law_rows(params) * LANES)  # the delay ring, the law's window
    gi, mi = np.zeros(LANES, np.int32), np.zeros(LANES, np.int32)
    for c in range(params.shape[0]):
        p = params[c]
        y0 = q0 + noise_q[0]
        x[:] = 0.0
        ring[:] = 0.0
        for b in range(LANES):
            x[Q + b], x[V + b], x[X1 + b], x[X2 + b], x[FAIL + b] = q0, v0, x10, x20, -1.0
            open_hold(x, b)
        law_init(p, x, y0)
        for k in range(n_steps):
            hold = of_step[k]
            before = h_before[hold] if hold >= 0 else 0.0
            span = h_after[hold] - before if hold >= 0 else 1.0
            stepping = with_steps and hold >= 0
            windowed = windowed_k[k] > 0
            rk, nq, nv, rdk, rddk = r[k], noise_q[k], noise_v[k], rd[k], rdd[k]
            t = k * h
            shared = law_shared(p, k, t, window)
            # the lookups of the sense (G0 at y) and of the first physics sub-step
            # (gravity at the midpoint angle): indices and fractions, then loads
            if uses_model:
                for b in range(LANES):
                    mi[b], x[M_FRAC + b] = lookup_index(
                        x[Q + b] + nq, start_rad, step_rad, n, per_n
                    )
                    midpoint = x[Q + b] + 0.5 * h_p * x[V + b]
                    gi[b], x[G_FRAC + b] = lookup_index(midpoint, start_rad, step_rad, n, per_n)
                for b in range(LANES):
                    x[MODEL + b] = lookup(nominal, 0, n, mi[b], x[M_FRAC + b])
            else:
                for b in range(LANES):
                    midpoint = x[Q + b] + 0.5 * h_p * x[V + b]
                    gi[b], x[G_FRAC + b] = lookup_index(midpoint, start_rad, step_rad, n, per_n)
            slot_in = (k % depth) * LANES
            slot_out = ((k + 1) % depth) * LANES
            for b in range(LANES):
                qb = x[Q + b]
                y = qb + nq
                tau = law(
                    p,
                    x,
                    ring,
                    b,
                    shared,
                    t,
                    h,
                    y,
                    x[V + b] + nv,
                    rk,
                    rdk,
                    rddk,
                    inertia,
                    x[MODEL + b],
                    ff_c,
                    ff_v,
                    tau_max,
                )
                error = float(np.float32(rk - qb))
                normalised = (rk - error - before) / span
                fold_metrics(
                    x, b, k, tau, tau_max, error, normalised, stepping, windowed, low, high, band
                )
                x[TAU + b] = tau
                x[APPLIED + b] = tau * gain  # without a delay
            if depth > 1:  # tau(k) into the ring, tau(k - delay) out (rows chosen per step:
                # in the loop above they would take it past LLVM's runtime checks)
                for b in range(LANES):
                    ring[np.uint64(slot_in + b)] = x[TAU + b]
                    x[APPLIED + b] = ring[np.uint64(slot_out + b)] * gain
            if closing[k] > 0:
                close_hold(
                    x,
                    out_holds[c],
                    hold,
                    t_s,
                    h_start[hold],
                    h_end[hold],
                    with_steps,
                    h_window[hold],
                )
            for sub in range(substeps):
                i = k * substeps + sub
                loaded = 1 if i >= body.payload_step else 0
                row, d_ext = body.link[loaded], external[i]
                # as scalars: read from an array inside the lane loop below, its entries
                # would have to be told apart from the rows the loop writes (the band's
                # step reads them after those stores), and the loop did not vectorise
                link = (row[0], row[1], row[2], row[3], row[4])
                table = loaded * n
                if sub > 0:
                    for b in range(LANES):
                        midpoint = x[Q + b] + 0.5 * h_p * x[V + b]
                        gi[b], x[G_FRAC + b] = lookup_index(midpoint, start_rad, step_rad, n, per_n)
                for b in range(LANES):
                    x[GRAVITY + b] = lookup(grav, table, n, gi[b], x[G_FRAC + b])
                last = sub == substeps - 1
                for b in range(LANES):
                    x1_before, x2_before, command = x[X1 + b], x[X2 + b], x[APPLIED + b]
                    torque, weighted, a1, a2 = compiled_actuator_step(
                        act, x1_before, x2_before, command
                    )
                    drive = compiled_drive_ripple(act, command, (x1_before, x2_before), (a1, a2))
                    qb, vb = compiled_link_step(
                        x[Q + b],
                        x[V + b],
                        torque - x[GRAVITY + b] - d_ext,
                        weighted - torque,
                        link,
                        h_p,
                        body.coulomb_nm,
                        drive,
                    )
                    ok = compiled_within_bounds(
                        rk - qb, vb, body.error_limit_rad, body.velocity_limit_rad_s
                    )
                    ok = ok or not last
                    failed = compiled_first_failure(x[FAIL + b], ok, float(k))
                    x[FAIL + b] = failed if last else x[FAIL + b]
                    x[Q + b] = compiled_parked(ok, qb, q0)
                    x[V + b] = compiled_parked(ok, vb, 0.0)
                    x[X1 + b] = compiled_parked(ok, a1, 0.0)
                    x[X2 + b] = compiled_parked(ok, a2, 0.0)
        for b in range(LANES):
            out_run[c, 0, b], out_run[c, 1, b] = x[7 * LANES + b], x[8 * LANES + b]
            out_run[c, 2, b], out_run[c, 3, b] = x[10 * LANES + b], x[FAIL + b]


# -- the laws: rows from LAW of the chunk's block x, window rows from `window` on --------


def _rows(name: str) -> Any:
    """The offsets of the controller's parameter rows by name (constants in numba)."""
    return get_controller(name).params.at


_D = _rows("dosmc")
Z1, Z2, Z3, Z4, TD_POS, TD_VEL, WINDOW_SUM = range(LAW, LAW + 7 * LANES, LANES)


@inline
def dosmc_rows(params: np.ndarray) -> int:
    """The longest window of the range's chunks."""
    most = 1
    for c in range(params.shape[0]):
        most = max(most, int(params[c, _D.window_steps]))
    return most


@inline
def dosmc_init(p: np.ndarray, x: np.ndarray, y0: float) -> None:
    for b in range(LANES):
        x[Z1 + b] = y0
        x[TD_POS + b] = y0


@inline
def dosmc_shared(
    p: np.ndarray, k: int, t: float, window: int
) -> tuple[int, float, float, Any, Any]:
    """Per chunk and step: the window slot's row, gamma, zeta1, and Phi and Gamma (every
    lane of a chunk has the same; `check_shared`)."""
    o = _D.observer
    zeta1 = math.exp(-t / p[_D.bound_decay_s]) if p[_D.bound_sigma3] != 0.0 else 1.0
    gamma = weighting(p[_D.rate_a], p[_D.window_s], t)
    phi = (
        p[o + 0 * LANES],
        p[o + 1 * LANES],
        p[o + 2 * LANES],
        p[o + 3 * LANES],
        p[o + 5 * LANES],
        p[o + 6 * LANES],
        p[o + 7 * LANES],
        p[o + 10 * LANES],
        p[o + 11 * LANES],
        p[o + 15 * LANES],
    )
    gam = (p[o + 16 * LANES], p[o + 17 * LANES], p[o + 18 * LANES], p[o + 19 * LANES])
    return window + (k % int(p[_D.window_steps])) * LANES, gamma, zeta1, phi, gam


@inline
def dosmc_law(
    p: np.ndarray,
    x: np.ndarray,
    w: np.ndarray,
    b: int,
    shared: Any,
    t: float,
    h: float,
    y: float,
    v: float,
    r: float,
    rd: float,
    rdd: float,
    inertia: float,
    model: float,
    ff_c: float,
    ff_v: float,
    tau_max: float,
) -> float:
    """One lane's control step: tau from the measured y, v, the reference, the model."""
    slot, gamma, zeta1, phi, gam = shared
    o = _D.observer
    c1 = p[_D.c1 + b]
    td_pos, td_vel = x[TD_POS + b], x[TD_VEL + b]
    qdd = fhan(td_pos - r, p[_D.td_damping + b] * td_vel, p[_D.td_r0 + b], p[_D.td_h0_s + b])
    qd = td_pos + h * td_vel
    qd_dot = td_vel + h * qdd
    x[TD_POS + b], x[TD_VEL + b] = qd, qd_dot
    innovation = y - x[Z1 + b]
    z1 = x[Z1 + b] + p[o + 20 * LANES + b] * innovation
    z2 = x[Z2 + b] + p[o + 21 * LANES + b] * innovation
    z3 = x[Z3 + b] + p[o + 22 * LANES + b] * innovation
    z4 = x[Z4 + b] + p[o + 23 * LANES + b] * innovation
    e1 = qd - y
    e2 = qd_dot - z2
    sliding = c1 * e1 + e2
    sw = switching(sliding, p[_D.boundary_layer + b])
    sample = gamma * vector_math.exp(-(z4 * z4) * p[_D.per_sigma_sq + b])
    at = np.uint64(slot + b)  # unsigned: no negative-index wrap in the lane loop
    window_sum = x[WINDOW_SUM + b] + (sample - w[at])
    w[at] = sample
    x[WINDOW_SUM + b] = window_sum
    f = clip(window_sum * p[_D.per_window_step + b], 0.0, 1.0)
    zeta23 = 1.0 if t < p[_D.bound_until_s + b] else 0.0
    bound_gain = zeta1 * p[_D.bound_sigma3 + b] + zeta23 * p[_D.bound_fu + b]
    bound = inertia * (bound_gain * sw - zeta23 * p[_D.bound_fl + b])
    feedforward = friction_feedforward(z2, ff_c, ff_v)
    accel = c1 * e2 + qdd + p[_D.xi + b] * sw + p[_D.k + b] * sliding
    tau = inertia * (accel - f * z3) + model + bound + feedforward
    tau = saturate(tau, tau_max)
    u = (tau - model - feedforward) * (1.0 / inertia)
    x[Z1 + b] = gam[0] * u + phi[0] * z1 + phi[1] * z2 + phi[2] * z3 + phi[3] * z4
    x[Z2 + b] = gam[1] * u + phi[4] * z2 + phi[5] * z3 + phi[6] * z4
    x[Z3 + b] = gam[2] * u + phi[7] * z3 + phi[8] * z4
    x[Z4 + b] = gam[3] * u + phi[9] * z4
    return tau


_P = _rows("pid")
INTEGRAL, DERIVATIVE = LAW, LAW + LANES


@inline
def pid_rows(params: np.ndarray) -> int:
    return 0


@inline
def pid_init(p: np.ndarray, x: np.ndarray, y0: float) -> None:
    pass


@inline
def pid_shared(p: np.ndarray, k: int, t: float, window: int) -> int:
    return 0


@inline
def pid_law(
    p: np.ndarray,
    x: np.ndarray,
    w: np.ndarray,
    b: int,
    shared: Any,
    t: float,
    h: float,
    y: float,
    v: float,
    r: float,
    rd: float,
    rdd: float,
    inertia: float,
    model: float,
    ff_c: float,
    ff_v: float,
    tau_max: float,
) -> float:
    """One lane's control step: tau from the measured y, v, the reference, the model."""
    kp, kd = p[_P.kp + b], p[_P.kd + b]
    e1 = r - y
    derivative = x[DERIVATIVE + b]
    derivative += p[_P.alpha + b] * ((rd - v) - derivative)
    x[DERIVATIVE + b] = derivative
    feedforward = friction_feedforward(v, ff_c, ff_v)
    held = x[INTEGRAL + b]
    integral = saturate(held + p[_P.ki + b] * e1 * h, p[_P.i_clamp_nm + b])
    unsaturated = kp * e1 + integral + kd * derivative + feedforward
    winding = abs(unsaturated) > tau_max and sign(unsaturated) == sign(e1)
    integral = held if winding else integral
    x[INTEGRAL + b] = integral
    return saturate(kp * e1 + integral + kd * derivative + feedforward, tau_max)


_L = _rows("ladrc")
LZ1, LZ2, LZ3 = LAW, LAW + LANES, LAW + 2 * LANES


@inline
def ladrc_init(p: np.ndarray, x: np.ndarray, y0: float) -> None:
    for b in range(LANES):
        x[LZ1 + b] = y0


@inline
def ladrc_shared(p: np.ndarray, k: int, t: float, window: int) -> tuple[Any, Any]:
    """Phi and Gamma of the ESO, the same for every lane of a chunk (`check_shared`)."""
    o = _L.observer
    phi = (
        p[o],
        p[o + LANES],
        p[o + 2 * LANES],
        p[o + 4 * LANES],
        p[o + 5 * LANES],
        p[o + 8 * LANES],
    )
    return phi, (p[o + 9 * LANES], p[o + 10 * LANES], p[o + 11 * LANES])


@inline
def ladrc_law(
    p: np.ndarray,
    x: np.ndarray,
    w: np.ndarray,
    b: int,
    shared: Any,
    t: float,
    h: float,
    y: float,
    v: float,
    r: float,
    rd: float,
    rdd: float,
    inertia: float,
    model: float,
    ff_c: float,
    ff_v: float,
    tau_max: float,
) -> float:
    """One lane's control step: tau from the measured y, v, the reference, the model."""
    phi, gam = shared
    o = _L.observer
    innovation = y - x[LZ1 + b]
    z1 = x[LZ1 + b] + p[o + 12 * LANES + b] * innovation
    z2 = x[LZ2 + b] + p[o + 13 * LANES + b] * innovation
    z3 = x[LZ3 + b] + p[o + 14 * LANES + b] * innovation
    b0 = p[_L.b0_scale + b] / inertia
    wc = p[_L.wc + b]
    u0 = wc * wc * (r - z1) + 2.0 * wc * (rd - z2) + rdd
    feedforward = friction_feedforward(z2, ff_c, ff_v)
    tau = saturate((u0 - z3) / b0 + feedforward, tau_max)
    u = b0 * (tau - feedforward)
    x[LZ1 + b] = gam[0] * u + phi[0] * z1 + phi[1] * z2 + phi[2] * z3
    x[LZ2 + b] = gam[1] * u + phi[3] * z2 + phi[4] * z3
    x[LZ3 + b] = gam[2] * u + phi[5] * z3
    return tau


_S = _rows("smc")


@inline
def smc_law(
    p: np.ndarray,
    x: np.ndarray,
    w: np.ndarray,
    b: int,
    shared: Any,
    t: float,
    h: float,
    y: float,
    v: float,
    r: float,
    rd: float,
    rdd: float,
    inertia: float,
    model: float,
    ff_c: float,
    ff_v: float,
    tau_max: float,
) -> float:
    """One lane's control step: tau from the measured y, v, the reference, the model."""
    slope = p[_S.c + b]
    e1 = r - y
    e2 = rd - v
    sliding = slope * e1 + e2
    reaching = p[_S.xi + b] * switching(sliding, p[_S.boundary_layer + b])
    accel = slope * e2 + rdd + reaching + p[_S.k + b] * sliding
    feedforward = friction_feedforward(v, ff_c, ff_v)
    return saturate(inertia * accel + model + feedforward, tau_max)


_R = _rows("ros2_pid")
I_TERM = LAW
EPSILON = 2.220446049250313e-16


@inline
def ros2_pid_law(
    p: np.ndarray,
    x: np.ndarray,
    w: np.ndarray,
    b: int,
    shared: Any,
    t: float,
    h: float,
    y: float,
    v: float,
    r: float,
    rd: float,
    rdd: float,
    inertia: float,
    model: float,
    ff_c: float,
    ff_v: float,
    tau_max: float,
) -> float:
    """One lane's control step: tau from the measured y, v, the reference, the model."""
    error = r - y
    error_dot = rd - v
    i_gain = p[_R.i + b]
    i_term = x[I_TERM + b]
    cmd_unsat = p[_R.p + b] * error + i_term + p[_R.d + b] * error_dot
    cmd = -tau_max if cmd_unsat < -tau_max else (tau_max if tau_max < cmd_unsat else cmd_unsat)
    strategy = p[_R.strategy + b]
    plain = h * i_gain * error
    back = h * (i_gain * error + p[_R.inverse_tracking + b] * (cmd - cmd_unsat))
    outward = abs(cmd_unsat - cmd) > EPSILON and error * cmd_unsat > 0.0
    by_back = back if abs(i_gain) > EPSILON else 0.0
    conditional = 0.0 if outward else plain
    grow = by_back if strategy == 2.0 else (conditional if strategy == 1.0 else plain)
    grow = 0.0 if abs(error) <= p[_R.deadband + b] else grow
    i_term = i_term + grow
    given_max, given_min = p[_R.i_max + b], p[_R.i_min + b]
    i_max = tau_max if tau_max < given_max else given_max  # min(given_max, tau_max)
    i_min = -tau_max if -tau_max > given_min else given_min  # max(given_min, -tau_max)
    x[I_TERM + b] = i_min if i_term < i_min else (i_max if i_max < i_term else i_term)
    return cmd


LAWS = {
    "dosmc": (dosmc_law, dosmc_rows, dosmc_init, dosmc_shared),
    "pid": (pid_law, pid_rows, pid_init, pid_shared),
    "ladrc": (ladrc_law, pid_rows, ladrc_init, ladrc_shared),
    "smc": (smc_law, pid_rows, pid_init, pid_shared),
    "ros2_pid": (ros2_pid_law, pid_rows, pid_init, pid_shared),
}
_compiled: dict[str, Any] = {}


def reference_for(name: str) -> Any:
    if name not in _compiled:
        law, rows, init, shared = LAWS[name]
        bound = bind(_reference, name, law=law, law_rows=rows, law_init=init, law_shared=shared)
        _compiled[name] = jit(bound)
    return _compiled[name]


def run_reference(inputs: Inputs) -> tuple[np.ndarray, np.ndarray]:
    """The reference loop over the same chunks and threads; (run outputs, hold figures)."""
    name = inputs.spec.name
    function = reference_for(name)
    params = inputs.params
    chunks = params.shape[0]
    holds = inputs.run.holds.start.shape[1]
    out_run = np.zeros((chunks, 4, LANES))
    out_holds = np.zeros((chunks, holds, HOLD_FIGURES, LANES))
    scalars = inputs.scalars()
    uses_model = bool(inputs.spec.uses_model)

    def run(first: int, stop: int) -> None:
        function(
            params[first:stop],
            out_run[first:stop],
            out_holds[first:stop],
            *scalars,
            inputs.shared_body,
            uses_model,
        )

    over_chunks(run, chunks)
    return out_run, out_holds


SHARED_ROWS = {
    "dosmc": [
        *(getattr(_D, key) for key in ("rate_a", "window_s", "bound_decay_s", "bound_sigma3")),
        *range(_D.observer, _D.observer + 20 * LANES, LANES),  # Phi and Gamma
    ],
    "ladrc": list(range(_L.observer, _L.observer + 12 * LANES, LANES)),
}


def check_shared(inputs: Inputs) -> None:
    """SystemExit unless every row the reference reads once per chunk agrees in it."""
    p = inputs.params.reshape(inputs.params.shape[0], -1, LANES)
    for offset in SHARED_ROWS.get(inputs.spec.name, []):
        row = offset // LANES
        if not np.all(p[:, row, :] == p[:, row, :1]):
            raise SystemExit(f"params row {row} differs within a chunk: the reference shares it")


def agreement(
    inputs: Inputs, work: np.ndarray, out_run: np.ndarray, out_holds: np.ndarray
) -> dict[str, Any]:
    """Lane by lane: how many outputs are exactly the kernel's, and the largest relative
    difference of the rest (over lanes and holds)."""
    rows = inputs.run.rows
    holds = out_holds.shape[1]
    project = {
        "sum_sq": work[:, ACCUMULATORS.rows["sum_sq"]],
        "variation": work[:, ACCUMULATORS.rows["variation"]],
        "saturated": work[:, ACCUMULATORS.rows["saturated"]],
        "fail_step": work[:, LANE.rows["fail"]],
    }
    mine = {key: out_run[:, i] for i, key in enumerate([*RUN_OUTPUTS, "fail_step"])}
    figures = work[:, rows.holds // LANES :][:, : holds * HOLD_FIGURES]
    figures = figures.reshape(work.shape[0], holds, HOLD_FIGURES, LANES)
    for f, key in enumerate(FIGURES):
        project[key], mine[key] = figures[:, :, f], out_holds[:, :, f]
    report = {}
    for key in project:
        a, b = project[key], mine[key]
        same = np.array_equal(a, b, equal_nan=True)
        finite = np.isfinite(a) & np.isfinite(b)
        scale = np.maximum(np.abs(a), 1e-300)
        rel = float(np.max(np.abs(a - b)[finite] / scale[finite])) if finite.any() else 0.0
        report[key] = {"identical": bool(same), "max_rel_difference": rel}
    return report


def best_of(
    function: Callable[[], Any], repeats: int, other: Callable[[], Any]
) -> tuple[float, float]:
    """Alternating timings of `function` and `other`, best of `repeats` each."""
    mine = theirs = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        function()
        mine = min(mine, time.perf_counter() - start)
        start = time.perf_counter()
        other()
        theirs = min(theirs, time.perf_counter() - start)
    return mine, theirs


def measure(name: str, batch: int, seconds: float, repeats: int) -> dict[str, Any]:
    inputs = Inputs(name, batch, seconds)
    check_shared(inputs)
    work = inputs.project()  # compile (or load) both, and the check on the same inputs
    out_run, out_holds = run_reference(inputs)
    agree = agreement(inputs, work, out_run, out_holds)
    project_s, reference_s = best_of(inputs.project, repeats, lambda: run_reference(inputs))
    lane_steps = inputs.params.shape[0] * LANES * inputs.n_steps
    flops = COMMON_FLOPS + (MODEL_FLOPS if inputs.spec.uses_model else 0) + LAW_FLOPS[name]
    return {
        "controller": name,
        "batch": batch,
        "steps": inputs.n_steps,
        "project_steps_per_s": lane_steps / project_s,
        "reference_steps_per_s": lane_steps / reference_s,
        "ratio": reference_s / project_s,  # project speed over the reference's
        "flops_per_step": flops,
        "project_gflops": flops * lane_steps / project_s / 1e9,
        "reference_gflops": flops * lane_steps / reference_s / 1e9,
        "agreement": agree,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--json", action="store_true", help="print JSON")
    parser.add_argument("--controllers", nargs="+", default=list(CONTROLLERS), choices=sorted(LAWS))
    parser.add_argument("--batch", type=int, default=4096)
    parser.add_argument("--seconds", type=float, default=4.0)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    configure_process()
    rows = [measure(name, args.batch, args.seconds, args.repeats) for name in args.controllers]
    if args.json:
        print(json.dumps(rows, indent=2))
        return
    print(f"B = {args.batch}, {args.seconds:g} s at 1 kHz, best of {args.repeats}, alternating")
    print(
        f"{'controller':>10} {'project':>12} {'reference':>12} {'ratio':>6} "
        f"{'flops':>6} {'GFLOP/s':>8} {'ref GFLOP/s':>11}  identical outputs"
    )
    for row in rows:
        same = sum(v["identical"] for v in row["agreement"].values())
        worst = max(v["max_rel_difference"] for v in row["agreement"].values())
        print(
            f"{row['controller']:>10} {row['project_steps_per_s'] / 1e6:>10.1f} M "
            f"{row['reference_steps_per_s'] / 1e6:>10.1f} M {row['ratio']:>6.2f} "
            f"{row['flops_per_step']:>6} {row['project_gflops']:>8.2f} "
            f"{row['reference_gflops']:>11.2f}  {same}/{len(row['agreement'])} "
            f"(worst relative difference {worst:.1e})"
        )


if __name__ == "__main__":
    main()
