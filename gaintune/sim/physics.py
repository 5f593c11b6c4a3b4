"""The plant's own update, written once for both modes: the link's step under friction
(eq. (27), exact over the step for held torques, stick-slip at the instant the velocity
reaches zero) and the divergence guard that parks a run which left its bounds.

Each function is plain Python over `select` and `sign`, which take floats inside the
compiled joint kernel (`sim.kernel` compiles them with `jit_inline`; numba lowers both to
selects, so the loop over a chunk's lanes still vectorises) and NumPy arrays in the arm
loop (`sim.arm`, every joint of every sample at once). The actuator between command and
link is `sim.actuators.actuator_step`, written the same way.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numba.extending import overload

from gaintune.sim.controllers._laws import sign as scalar_sign


def select(condition: Any, if_true: Any, if_false: Any) -> Any:
    """`if_true` where `condition` holds, else `if_false` (element-wise on arrays)."""
    return np.where(condition, if_true, if_false)


def sign(x: Any) -> Any:
    """-1, 0 or 1 (element-wise on arrays)."""
    return np.sign(x)


@overload(select)
def _select_compiled(condition: Any, if_true: Any, if_false: Any) -> Any:
    def compiled(condition: Any, if_true: Any, if_false: Any) -> Any:
        return if_true if condition else if_false

    return compiled


@overload(sign)
def _sign_compiled(x: Any) -> Any:
    def compiled(x: Any) -> Any:
        return scalar_sign(x)  # the controllers' own, written as selects

    return compiled


def link_coefficients(inertia_kgm2: float, viscous_nm_s: float, h_s: float) -> np.ndarray:
    """What `link_step` needs of a link of inertia D and viscous friction f_c2 over steps
    of h: [1/D, a = f_c2/D, exp(-a h), P1(h), P2(h)], P1 and P2 as `_viscous_integrals`
    defines them but exact (from expm1) for the whole step."""
    decay = viscous_nm_s / inertia_kgm2
    if decay * h_s < 1e-8:  # no viscous friction to speak of: expm1 would lose digits
        p1, p2 = _viscous_integrals(decay, h_s)
    else:
        p1 = -math.expm1(-decay * h_s) / decay
        p2 = (h_s - p1) / decay
    return np.array([1.0 / inertia_kgm2, decay, math.exp(-decay * h_s), p1, p2])


def _viscous_integrals(decay: Any, t_s: Any) -> tuple[Any, Any]:
    """P1(t) = integral of exp(-a s) over [0, t] and P2(t) = the integral of P1 over
    [0, t], the velocity and position a unit acceleration gives against viscous decay a
    from rest, by their Taylor series in x = a t: exact to x^5/120 relative, which is
    below 1e-7 for the x = a h <= 0.05 of a link a step of h leaves well resolved."""
    x = decay * t_s
    p1 = t_s * (1.0 - x / 2.0 * (1.0 - x / 3.0 * (1.0 - x / 4.0 * (1.0 - x / 5.0))))
    p2 = t_s * t_s * (0.5 - x / 6.0 * (1.0 - x / 4.0 * (1.0 - x / 5.0 * (1.0 - x / 6.0))))
    return p1, p2


@overload(_viscous_integrals, inline="always")
def _viscous_integrals_compiled(decay: Any, t_s: Any) -> Any:
    return _viscous_integrals  # arithmetic only: the same function compiles as it is


def link_step(
    q_rad: Any,
    v_rad_s: Any,
    net_nm: Any,
    ripple_nm: Any,
    link: Any,
    h_s: float,
    coulomb_nm: Any,
) -> tuple[Any, Any]:
    """The link's angle and velocity after a step of h under D v' = net - f_c1 sgn(v) -
    f_c2 v (eq. (27)) with `net` (every torque but friction) held over the step; the
    actuator's torque varies within it, and `ripple_nm`, its time-weighted average minus
    its average (`sim.actuators`), is what that adds to the angle of a link sliding on.

    Exact for a held `net` (the error left is how gravity varies within the step: it is
    read at the step's midpoint angle): while the velocity
    keeps its sign the friction direction is fixed and the motion is the linear system's
    own (exp(-a h) and its integrals, `link_coefficients`); a velocity that reaches zero
    within the step stops there, at the instant the same motion gives, and from then on
    the link sticks while |net| stays within the Coulomb level, or breaks away towards
    `net` for the rest of the step. A stuck link (v = 0) starts at that decision.

    `link` is `link_coefficients`' five values: an array (of arrays per joint in arm
    mode), or in the joint kernel a tuple of one lane's."""
    inverse_inertia, decay, fade, p1, p2 = link[0], link[1], link[2], link[3], link[4]
    direction = sign(v_rad_s)
    accel = (net_nm - coulomb_nm * direction) * inverse_inertia  # while sliding on
    v_on = fade * v_rad_s + p1 * accel
    q_on = q_rad + p1 * v_rad_s + p2 * (accel + ripple_nm * inverse_inertia)
    keeps_on = v_on * direction > 0.0  # never for a stuck link: direction 0
    # stopping: ln(1 + a z) / a for z = -v / accel, the stop without viscous friction
    z = -v_rad_s / select(accel == 0.0, 1.0, accel)
    y = decay * z
    t_stop = z * (1.0 - y / 2.0 * (1.0 - 2.0 * y / 3.0 * (1.0 - 3.0 * y / 4.0 * (1.0 - 0.8 * y))))
    t_stop = select(direction == 0.0, 0.0, select(t_stop < h_s, t_stop, h_s))
    stop1, stop2 = _viscous_integrals(decay, t_stop)
    q_stop = q_rad + stop1 * v_rad_s + stop2 * accel
    rest1, rest2 = _viscous_integrals(decay, h_s - t_stop)
    away = (net_nm - coulomb_nm * sign(net_nm)) * inverse_inertia
    breaks = abs(net_nm) > coulomb_nm
    v_rest = select(breaks, rest1 * away, 0.0)
    q_rest = q_stop + select(breaks, rest2 * away, 0.0)
    return select(keeps_on, q_on, q_rest), select(keeps_on, v_on, v_rest)


def within_bounds(
    error_rad: Any, velocity_rad_s: Any, error_limit_rad: float, velocity_limit_rad_s: float
) -> Any:
    """Whether a run is still inside its divergence bounds (per joint on arrays)."""
    return (abs(error_rad) <= error_limit_rad) & (abs(velocity_rad_s) <= velocity_limit_rad_s)


def first_failure(fail_step: Any, ok: Any, k: Any) -> Any:
    """The control step at which a run first left its bounds: `k` now if it has just
    left them, else what it was (negative while the run has not failed)."""
    return select(ok, fail_step, select(fail_step < 0, k, fail_step))


def parked(ok: Any, value: Any, at_rest: Any) -> Any:
    """A state of a run that left its bounds goes back to rest (the joint's initial angle,
    no velocity, a relaxed actuator), so a diverged lane cannot overflow the others' sums;
    its metrics stop at its failure step."""
    return select(ok, value, at_rest)
