"""The baseline: the DOSMC joint loop as a plain per-sample, per-step Python loop.

Same plant, actuator, controller and order of operations as the compiled kernel
(`sim.kernel` + `sim.controllers.dosmc`), written with floats, lists and `math`, so that
the benchmark compares one computation done two ways; `max_difference` checks that.
"""

from __future__ import annotations

import math

import numpy as np

from gaintune.sim.physics import link_coefficients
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
        x1, x2 = a[0] * x1 + a[1] * x2 + a[4] * tau, a[2] * x1 + a[3] * x2 + a[5] * tau
        loaded = 1 if k >= inputs.payload_step else 0
        net = link - _interp(gravity[loaded], start, dq, q + 0.5 * h * v) - external[k]
        q, v = _link_step(q, v, net, ripple, links[loaded], h, coulomb)
    return positions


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
