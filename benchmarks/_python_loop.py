"""The baseline: the DOSMC joint loop as a plain per-sample, per-step Python loop.

Same plant, actuator, controller and order of operations as the compiled kernel
(`sim.kernel` + `sim.controllers.dosmc`), written with floats, lists and `math`, so that
the benchmark compares one computation done two ways; `max_difference` checks that.
"""

from __future__ import annotations

import math

import numpy as np

from sim.controllers import dosmc
from sim.runner import Plant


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


def run_dosmc(plant: Plant, params_row: np.ndarray, h: float) -> list[float]:
    """One closed loop (one sample); returns the position trajectory."""
    p = [float(x) for x in params_row]
    phi_obs = p[dosmc.OBS : dosmc.OBS + 16]
    g_u = p[dosmc.OBS + 16 : dosmc.OBS + 20]
    l_obs = p[dosmc.OBS + 20 : dosmc.OBS + 24]
    window = int(p[dosmc.WINDOW])
    buffer = [0.0] * window
    # DOSMC feeds back the GPIO's velocity z2, never the measured velocity channel
    r, noise_q = plant.reference.position.tolist(), plant.noise_q.tolist()
    external = plant.external_nm.tolist()
    nominal = plant.nominal_gravity.tolist()
    gravity = [plant.plant_gravity[0].tolist(), plant.plant_gravity[1].tolist()]
    inertia = plant.plant_inertia.tolist()
    a = plant.actuator.tolist()
    start, dq = plant.gravity_start_rad, plant.gravity_step_rad
    d0, tau_max = plant.inertia0, plant.tau_max
    q, v, x1, x2 = plant.initial_rad, 0.0, 0.0, 0.0
    z = [q + noise_q[0], 0.0, 0.0, 0.0]
    td_pos, td_vel, w_sum, w_idx = q + noise_q[0], 0.0, 0.0, 0
    positions = []
    for k in range(len(r)):
        t = k * h
        y = q + noise_q[k]
        tau_model = _interp(nominal, start, dq, y)
        qdd = _fhan(td_pos - r[k], p[dosmc.TDC] * td_vel, p[dosmc.R0], p[dosmc.H0])
        td_pos, td_vel = td_pos + h * td_vel, td_vel + h * qdd
        qd, qd_dot = td_pos, td_vel
        innovation = y - z[0]
        z = [z[i] + l_obs[i] * innovation for i in range(4)]
        e1, e2 = qd - y, qd_dot - z[1]
        sliding = p[dosmc.C1] * e1 + e2
        sw = _sign(sliding) if p[dosmc.BL] <= 0.0 else max(-1.0, min(1.0, sliding / p[dosmc.BL]))
        phi = math.exp(-(z[3] * z[3]) / (p[dosmc.SIGMA] ** 2))
        gamma = 0.0 if t < p[dosmc.TF] else 1.0 - math.exp(-p[dosmc.RATE] * (t - p[dosmc.TF]))
        w_sum += gamma * phi - buffer[w_idx]
        buffer[w_idx] = gamma * phi
        w_idx = (w_idx + 1) % window
        f = min(1.0, max(0.0, w_sum / window))
        zeta1 = math.exp(-t / p[dosmc.TAUZ])
        zeta23 = 1.0 if t < p[dosmc.TZETA] else 0.0
        bound = d0 * ((zeta1 * p[dosmc.SIGMA3] + zeta23 * p[dosmc.FU]) * sw - zeta23 * p[dosmc.FL])
        ff = plant.ff_coulomb * _sign(z[1]) + plant.ff_viscous * z[1]
        accel = p[dosmc.C1] * e2 + qdd + p[dosmc.XI] * sw + p[dosmc.K] * sliding
        tau = d0 * (accel - f * z[2]) + tau_model + bound + ff
        tau = max(-tau_max, min(tau_max, tau))
        u = (tau - tau_model - ff) / d0
        z = [sum(phi_obs[4 * i + j] * z[j] for j in range(4)) + g_u[i] * u for i in range(4)]
        positions.append(q)
        link = a[6] * x1 + a[7] * x2 + a[8] * tau
        x1, x2 = a[0] * x1 + a[1] * x2 + a[4] * tau, a[2] * x1 + a[3] * x2 + a[5] * tau
        loaded = 1 if k >= plant.payload_step else 0
        net = link - _interp(gravity[loaded], start, dq, q) - external[k]
        impulse = inertia[loaded] * v / h + net
        if abs(impulse) <= plant.coulomb:
            v = 0.0
        else:
            v = (impulse - plant.coulomb * _sign(impulse)) / (inertia[loaded] / h + plant.viscous)
        q += h * v
    return positions
