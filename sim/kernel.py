"""The fused, compiled closed loop of the single-joint plant: one kernel per controller.

Batch axis first; `prange` over the batch, so each thread runs whole closed loops with
their state in registers and no Python in the inner loop.

Plant per physics step h_p (eq. (1) for one joint, eq. (27) friction):
    D q'' = T_L - G(q) - d1 - f_c1 sgn(q') - f_c2 q'
integrated semi-implicitly: viscous and Coulomb friction are implicit (a time-stepping
stick-slip treatment: the velocity sticks at 0 while the other torques stay below the
Coulomb level), so friction neither chatters nor creeps at rest; then q += h_p q'.
The actuator receives the command of `delay_steps` control periods before (0 before that).
"""

from __future__ import annotations

import types
from collections.abc import Callable
from typing import Any

import numba as nb
import numpy as np

from sim.actuators import actuator_step
from sim.controllers._laws import sign

compiled_actuator_step = nb.njit(cache=True, nogil=True, inline="always")(actuator_step)


@nb.njit(cache=True, nogil=True, inline="always")
def interpolate_periodic(table: np.ndarray, q_start: float, dq: float, q: float) -> float:
    """Linear interpolation in a table over one period starting at q_start."""
    x = (q - q_start) / dq
    i0 = np.floor(x)
    frac = x - i0
    n = table.size
    i = int(i0) % n
    return (1.0 - frac) * table[i] + frac * table[(i + 1) % n]


@nb.njit(cache=True, nogil=True, inline="always")
def friction_step(
    v: float, tau_net: float, inertia: float, h: float, coulomb: float, viscous: float
) -> float:
    """Velocity after one implicit step of D v' = tau_net - coulomb sgn(v') - viscous v'."""
    impulse = inertia * v / h + tau_net
    if abs(impulse) <= coulomb:
        return 0.0  # stick: static friction balances the other torques exactly
    return (impulse - coulomb * sign(impulse)) / (inertia / h + viscous)


# The loop below is a template: `make_joint_kernel` compiles one copy per controller with
# `init` and `step` bound as globals. Not a closure: numba keys a cached closure on its
# cell contents, which for a compiled function differ in every process, so a closure
# kernel would compile again at every start.
init: Any = None
step: Any = None


def _joint_kernel(
    params: np.ndarray,
    state: np.ndarray,
    h: float,
    substeps: int,
    r: np.ndarray,
    rd: np.ndarray,
    rdd: np.ndarray,
    noise_q: np.ndarray,
    noise_v: np.ndarray,
    d_ext: np.ndarray,
    q_initial: float,
    plant_inertia: np.ndarray,
    plant_gravity: np.ndarray,
    nominal_gravity: np.ndarray,
    g_start: float,
    g_dq: float,
    payload_step: int,
    inertia0: float,
    ff_c1: float,
    ff_c2: float,
    coulomb: float,
    viscous: float,
    tau_max: float,
    act: np.ndarray,
    delay_steps: int,
    err_limit: float,
    v_limit: float,
    err_out: np.ndarray,
    tau_out: np.ndarray,
    tv_out: np.ndarray,
    sat_out: np.ndarray,
    fail_out: np.ndarray,
) -> None:
    batch = params.shape[0]
    n_steps = r.size
    h_p = h / substeps
    record_tau = tau_out.shape[1] == n_steps
    for b in nb.prange(batch):
        p = params[b]
        s = state[b]
        q = q_initial
        v = 0.0
        x1 = 0.0
        x2 = 0.0
        tau_prev = 0.0
        tv = 0.0
        saturated = 0
        pending = np.zeros(delay_steps + 1)  # ring of the commands not yet applied
        fail_out[b] = -1
        init(p, s, q + noise_q[0])
        for k in range(n_steps):
            t = k * h
            y = q + noise_q[k]
            tau_model = interpolate_periodic(nominal_gravity, g_start, g_dq, y)
            tau = step(
                p,
                s,
                t,
                h,
                y,
                v + noise_v[k],
                r[k],
                rd[k],
                rdd[k],
                inertia0,
                tau_model,
                ff_c1,
                ff_c2,
                tau_max,
            )
            if k > 0:
                tv += abs(tau - tau_prev)
            tau_prev = tau
            if abs(tau) >= tau_max * (1.0 - 1e-12):
                saturated += 1
            if record_tau:
                tau_out[b, k] = tau
            err_out[b, k] = r[k] - q
            pending[k % (delay_steps + 1)] = tau
            applied = pending[(k + 1) % (delay_steps + 1)]  # tau(k - delay), 0 before
            for j in range(substeps):
                i = k * substeps + j
                link_tau, x1, x2 = compiled_actuator_step(act, x1, x2, applied)  # eq. (26)
                loaded = 1 if i >= payload_step else 0
                gravity = interpolate_periodic(plant_gravity[loaded], g_start, g_dq, q)
                v = friction_step(
                    v,
                    link_tau - gravity - d_ext[i],
                    plant_inertia[loaded],
                    h_p,
                    coulomb,
                    viscous,
                )
                q += h_p * v
            if not (abs(r[k] - q) <= err_limit and abs(v) <= v_limit):
                fail_out[b] = k
                for kk in range(k + 1, n_steps):
                    err_out[b, kk] = np.nan
                break
        tv_out[b] = tv
        sat_out[b] = saturated


def make_joint_kernel(name: str, init: Any, step: Any, cache: bool = True) -> Callable[..., None]:
    """Compile the closed loop around one controller's `init` and `step`.

    Each controller gets its own copy of `_joint_kernel` (own name, so its own cache file)
    whose globals `init` and `step` are that controller's.
    """
    template = _joint_kernel
    namespace = {**template.__globals__, "init": init, "step": step}
    function = types.FunctionType(template.__code__, namespace, f"joint_kernel_{name}")
    function.__qualname__ = f"joint_kernel_{name}"
    function.__doc__ = template.__doc__
    compiled: Callable[..., None] = nb.njit(cache=cache, parallel=True, nogil=True)(function)
    return compiled
