"""The baseline: the DOSMC joint loop as a plain per-sample, per-step Python loop.

Same plant, actuator, controller and order of operations as the compiled kernel
(`sim.kernel` + `sim.controllers.dosmc`), written with floats, lists and `math`, so that
the benchmark compares one computation done two ways; `max_difference` checks that.
"""

from __future__ import annotations

import math

import numpy as np

from gaintune.sim.actuators import drive_ripple
from gaintune.sim.physics import (
    LAST_CREEP,
    LEAST_SWING_RAD_S,
    LEAST_WIDTH,
    PER_HALF_PI,
    SETTLING_SQUARINGS,
    cos_half_pi,
    link_coefficients,
    sin_half_pi,
)
from gaintune.sim.plant import JointPlant


def _sign(x: float) -> float:
    return 1.0 if x > 0.0 else (-1.0 if x < 0.0 else 0.0)


def _fhan(x1: float, x2: float, r0: float, h0: float) -> float:
    d = max(r0 * h0 * h0, 1e-300)
    a0 = h0 * x2
    y = x1 + a0
    a1 = math.sqrt(d * (d + 8.0 * abs(y)))
    a2 = a0 + _sign(y) * (a1 - d) / 2.0
    s1 = (_sign(y + d) - _sign(y - d)) / 2.0
    a = (a0 + y - a2) * s1 + a2
    s2 = (_sign(a + d) - _sign(a - d)) / 2.0
    return -r0 * (a / d - _sign(a)) * s2 - r0 * _sign(a)


def _interp(table: list[float], start: float, dq: float, q: float) -> float:
    x = (q - start) / dq
    i0 = math.floor(x)
    frac = x - i0
    n = len(table)
    i = int(i0) % n
    return (1.0 - frac) * table[i] + frac * table[(i + 1) % n]


def run_dosmc(plant: JointPlant, params: dict[str, np.ndarray], h: float) -> list[float]:
    """One closed loop (one sample: its gains and `dosmc.prepare`'s columns); returns the
    positions."""
    p = {name: float(np.ravel(value)[0]) for name, value in params.items() if name != "observer"}
    observer = [float(x) for x in np.ravel(params["observer"])]
    phi_obs, g_u, l_obs = observer[:16], observer[16:20], observer[20:24]
    window = int(p["window_steps"])
    buffer = [0.0] * window
    inputs = plant.inputs
    # DOSMC feeds back the GPIO's velocity z2, never the measured velocity channel
    r, noise_q = plant.reference.position.tolist(), inputs.noise_q[0].tolist()
    external = inputs.external_nm[0].tolist()
    nominal = plant.nominal_gravity_nm.tolist()
    gravity = [plant.gravity_nm[0].tolist(), plant.gravity_nm[1].tolist()]
    links = [
        link_coefficients(d, float(inputs.viscous_nm_s[0]), h).tolist() for d in plant.inertia_kgm2
    ]
    a = inputs.actuator.tolist()
    start, dq = plant.gravity_start_rad, plant.gravity_step_rad
    d0, tau_max = float(inputs.inertia0_kgm2[0]), float(inputs.tau_max_nm[0])
    coulomb = float(inputs.coulomb_nm[0])
    ff_coulomb, ff_viscous = float(inputs.ff_coulomb_nm[0]), float(inputs.ff_viscous_nm_s[0])
    q, v, x1, x2 = float(inputs.initial_rad[0]), 0.0, 0.0, 0.0
    z = [q + noise_q[0], 0.0, 0.0, 0.0]
    td_pos, td_vel, w_sum, w_idx = q + noise_q[0], 0.0, 0.0, 0
    c1, bl, t_f = p["c1"], p["boundary_layer"], p["window_s"]
    positions = []
    for k in range(len(r)):
        t = k * h
        y = q + noise_q[k]
        tau_model = _interp(nominal, start, dq, y)
        qdd = _fhan(td_pos - r[k], p["td_damping"] * td_vel, p["td_r0"], p["td_h0_s"])
        td_pos, td_vel = td_pos + h * td_vel, td_vel + h * qdd
        qd, qd_dot = td_pos, td_vel
        innovation = y - z[0]
        z = [z[i] + l_obs[i] * innovation for i in range(4)]
        e1, e2 = qd - y, qd_dot - z[1]
        sliding = c1 * e1 + e2
        sw = _sign(sliding) if bl <= 0.0 else max(-1.0, min(1.0, sliding / bl))
        phi = math.exp(-(z[3] * z[3]) / (p["sigma_z4"] ** 2))
        gamma = 0.0 if t < t_f else 1.0 - math.exp(-p["rate_a"] * (t - t_f))
        w_sum += gamma * phi - buffer[w_idx]
        buffer[w_idx] = gamma * phi
        w_idx = (w_idx + 1) % window
        f = min(1.0, max(0.0, w_sum / window))
        zeta1 = math.exp(-t / p["bound_decay_s"])
        zeta23 = 1.0 if t < p["bound_until_s"] else 0.0
        bound_gain = zeta1 * p["bound_sigma3"] + zeta23 * p["bound_fu"]
        bound = d0 * (bound_gain * sw - zeta23 * p["bound_fl"])
        ff = ff_coulomb * _sign(z[1]) + ff_viscous * z[1]
        accel = c1 * e2 + qdd + p["xi"] * sw + p["k"] * sliding
        tau = d0 * (accel - f * z[2]) + tau_model + bound + ff
        tau = max(-tau_max, min(tau_max, tau))
        u = (tau - tau_model - ff) / d0
        z = [sum(phi_obs[4 * i + j] * z[j] for j in range(4)) + g_u[i] * u for i in range(4)]
        positions.append(q)
        link = a[6] * x1 + a[7] * x2 + a[8] * tau
        ripple = a[9] * x1 + a[10] * x2 + a[11] * tau - link
        x1_after = a[0] * x1 + a[1] * x2 + a[4] * tau
        x2_after = a[2] * x1 + a[3] * x2 + a[5] * tau
        drive = drive_ripple(a, tau, (x1, x2), (x1_after, x2_after))  # the package's
        x1, x2 = x1_after, x2_after
        loaded = 1 if k >= inputs.payload_step else 0
        net = link - _interp(gravity[loaded], start, dq, q + 0.5 * h * v) - external[k]
        banded = _band_step(q, v, net, links[loaded], h, coulomb, drive)
        q, v = banded if banded else _link_step(q, v, net, ripple, links[loaded], h, coulomb)
    return positions


def _band_step(
    q: float,
    v: float,
    net: float,
    link: list[float],
    h: float,
    coulomb: float,
    drive: tuple[float, float, float, float, float],
) -> tuple[float, float] | None:
    """`sim.physics._band_phase` and what `link_step` does after it, with branches (the
    package's polynomials and constants); None where the band does not apply: a link
    within the drive ripple's swing creeps towards the dither law's V* or crosses the
    band out."""
    inverse_inertia, decay = link[0], link[1]
    ripple_amplitude_nm = drive[0]
    swing, ripple_v0, ripple_v1, ripple_q = (x * inverse_inertia for x in drive[1:])
    mean_v = v - ripple_v0
    mean_accel = net * inverse_inertia - (ripple_v1 - ripple_v0) * (1.0 / h)
    friction = coulomb * inverse_inertia
    loosened = abs(mean_accel) + ripple_amplitude_nm * inverse_inertia > friction
    if not (abs(mean_v) < swing and swing > LEAST_SWING_RAD_S and coulomb > 0.0 and loosened):
        return None
    s = _sign(mean_accel)
    if abs(mean_accel) < friction:  # creeping
        held = mean_accel / friction * (1.0 - decay * swing / friction)
        held = max(-LAST_CREEP, min(LAST_CREEP, held))
        creep_v = swing * sin_half_pi(held)
        width = max(cos_half_pi(held), LEAST_WIDTH)
        x = (decay + friction / swing / width * PER_HALF_PI) * h
        settle = (1.0 + x / 2.0**SETTLING_SQUARINGS) ** -(2**SETTLING_SQUARINGS)
        travel = creep_v * h + (mean_v - creep_v) * (1.0 - settle) * h / x
        return q + travel + ripple_q, creep_v + (mean_v - creep_v) * settle + ripple_v1
    crossing = abs(mean_accel) - 0.5 * friction * (1.0 + s * mean_v / swing)
    t_out = (swing - s * mean_v) / crossing
    if t_out >= h:
        travel = mean_v * h + 0.5 * s * crossing * h * h
        return q + travel + ripple_q, mean_v + s * crossing * h + ripple_v1
    rest1, rest2 = _integrals(decay, h - t_out)
    edge, slide = s * swing, mean_accel - s * friction
    travel = 0.5 * (mean_v + edge) * t_out + rest1 * edge + rest2 * slide
    return q + travel + ripple_q, (1.0 - decay * rest1) * edge + rest1 * slide + ripple_v1


def _link_step(
    q: float, v: float, net: float, ripple: float, link: list[float], h: float, coulomb: float
) -> tuple[float, float]:
    """`sim.physics.link_step` with branches: slide on, or stop and stick or break away."""
    inverse_inertia, decay, fade, p1, p2 = link
    direction = _sign(v)
    accel = (net - coulomb * direction) * inverse_inertia
    v_on = fade * v + p1 * accel
    if v_on * direction > 0.0:
        return q + p1 * v + p2 * (accel + ripple * inverse_inertia), v_on
    t_stop = 0.0
    if direction != 0.0:  # the instant the velocity reaches zero: ln(1 + a z) / a
        z = -v / accel
        t_stop = min(h, math.log1p(decay * z) / decay if decay > 0.0 else z)
    q += _integrals(decay, t_stop)[0] * v + _integrals(decay, t_stop)[1] * accel
    if abs(net) <= coulomb:
        return q, 0.0
    away = (net - coulomb * _sign(net)) * inverse_inertia
    rest1, rest2 = _integrals(decay, h - t_stop)
    return q + rest2 * away, rest1 * away


def _integrals(decay: float, t: float) -> tuple[float, float]:
    """P1(t), P2(t) of `sim.physics`, from exp: the velocity and position of a unit
    acceleration against viscous decay."""
    if decay == 0.0:
        return t, 0.5 * t * t
    p1 = -math.expm1(-decay * t) / decay
    return p1, (t - p1) / decay
