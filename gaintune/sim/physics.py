"""The plant's own update, written once for both modes: the link's step under friction
(eq. (27), exact over the step for held torques, stick-slip at the instant the velocity
reaches zero; within the two-mass drive's ripple swing, the ripple-averaged friction
under which a held link creeps) and the divergence guard that parks a run which left
its bounds.

Each function is plain Python over `select` and `sign`, which take floats inside the
compiled joint kernel (`compiled_link_step`, inlined into the kernel's IR; numba lowers
both to selects, so the loop over a chunk's lanes still vectorises) and NumPy arrays in the arm
loop (`sim.arm`, every joint of every sample at once). The actuator between command and
link is `sim.actuators.actuator_step`, written the same way.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numba.extending import overload

from gaintune.sim.compiling import bind
from gaintune.sim.controllers._laws import jit_inline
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


PER_HALF_PI = 2.0 / math.pi
TWO_THIRDS = 2.0 / 3.0
# sin(pi x / 2) and cos(pi x / 2) on [-1, 1] as polynomials in x of degree 7 and 6, the
# coefficients of a least-squares fit reweighted towards the largest error (near minimax:
# within 5.9e-7 and 6.7e-6, tests/test_drive_ripple.py)
SINE_FIT = (1.570791010990792, -0.6458928487107396, 0.0794343426233527, -0.004333093971590207)
COSINE_FIT = (0.9999932951582031, -1.2334845008729733, 0.25258022955118, -0.019095727749694758)
# cos(pi V* / (2 U)) at least this: the fit is -6.7e-6 at |x| = 1, and a creep at the
# band's edge relaxes at once anyway
LEAST_WIDTH = 1e-4
# P1(t) / t = sum (-x)^k / (k+1)!, P2(t) / t^2 = sum (-x)^k / (k+2)!: SERIES[k] =
# (-1)^(k+1) / (k+2)! is the coefficient of x^(k+1) in P1 / t and minus that of x^k in
# P2 / t^2
SERIES = (-0.5, 1.0 / 6.0, -1.0 / 24.0, 1.0 / 120.0, -1.0 / 720.0)
# the band applies above this swing (rad/s): below it the creep is nothing, and 1 / U^2
# would overflow
LEAST_SWING_RAD_S = 1e-12
SETTLING_SQUARINGS = 10  # exp(-x) as (1 + x / 2^10)^-(2^10)
LAST_CREEP = 1.0 - 1e-9  # a creep at the band's edge: the law's slope there is infinite


# `sim.actuators.drive_ripple` of a drive that does not ring (the ideal actuator's)
STILL_DRIVE = (0.0, 0.0, 0.0, 0.0, 0.0)


def sin_half_pi(x: Any) -> Any:
    """sin(pi x / 2) for |x| <= 1 within 6e-7 (`SINE_FIT`), in Horner's form: products
    and sums only, so that the lane loop stays vectorised and short (numba calls libm's
    sin one lane at a time), and the same in both modes."""
    x2 = x * x
    c = SINE_FIT
    return x * (c[0] + x2 * (c[1] + x2 * (c[2] + x2 * c[3])))


def cos_half_pi(x: Any) -> Any:
    """cos(pi x / 2) for |x| <= 1 within 7e-6 (`COSINE_FIT`), as `sin_half_pi`."""
    x2 = x * x
    c = COSINE_FIT
    return c[0] + x2 * (c[1] + x2 * (c[2] + x2 * c[3]))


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


def link_coefficient_rows(inertia_kgm2: np.ndarray, viscous_nm_s: Any, h_s: float) -> np.ndarray:
    """`link_coefficients` of many links at once, (5, *shape): arm mode's coupled step,
    whose effective inertias move with the arm (NumPy's exp and expm1, which may differ
    from `math`'s in the last bit: the joint kernel's coefficients stay `math`'s)."""
    decay = viscous_nm_s / inertia_kgm2
    slow = decay * h_s < 1e-8
    rate = np.where(slow, 1.0, decay)
    series1, series2 = _viscous_integrals(decay, h_s)
    p1 = np.where(slow, series1, -np.expm1(-decay * h_s) / rate)
    p2 = np.where(slow, series2, (h_s - p1) / rate)
    return np.stack([1.0 / inertia_kgm2, decay, np.exp(-decay * h_s), p1, p2])


def _viscous_integrals(decay: Any, t_s: Any) -> tuple[Any, Any]:
    """P1(t) = integral of exp(-a s) over [0, t] and P2(t) = the integral of P1 over
    [0, t], the velocity and position a unit acceleration gives against viscous decay a
    from rest, by their Taylor series in x = a t: the first term left out is x^5/720,
    below 1e-7 for the x = a h <= 0.05 of a link a step of h leaves well resolved. In
    Horner's form (products and sums: without fast-math a division by a constant
    stays a division)."""
    x = decay * t_s
    c = SERIES
    p1 = t_s * (1.0 + x * (c[0] + x * (c[1] + x * (c[2] + x * c[3]))))
    p2 = t_s * t_s * (0.5 - x * (c[1] + x * (c[2] + x * (c[3] + x * c[4]))))
    return p1, p2


def link_step(
    q_rad: Any,
    v_rad_s: Any,
    net_nm: Any,
    ripple_nm: Any,
    link: Any,
    h_s: float,
    coulomb_nm: Any,
    drive: Any,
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

    Within the two-mass drive's ripple swing the step is `_band_phase`'s (a link held by
    friction creeps) up to where the same stop, break-away and sliding on take over;
    `drive` is `sim.actuators.drive_ripple`'s five values, `STILL_DRIVE` for a drive
    that does not ring.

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
    t_stop = z * (1.0 - y * 0.5 * (1.0 - y * TWO_THIRDS * (1.0 - y * 0.75 * (1.0 - 0.8 * y))))
    t_stop = select(direction == 0.0, 0.0, select(t_stop < h_s, t_stop, h_s))
    stop1, stop2 = _viscous_integrals(decay, t_stop)
    q_stop = q_rad + stop1 * v_rad_s + stop2 * accel
    away = (net_nm - coulomb_nm * sign(net_nm)) * inverse_inertia
    breaks = abs(net_nm) > coulomb_nm
    in_band, t_band, travel, v_band, accel_band, ripple_q, ripple_v = _band_phase(
        v_rad_s, net_nm, link, h_s, coulomb_nm, drive
    )
    # the rest of the step after a stop (stuck, or breaking away), after crossing the
    # band (sliding on from its edge), or none after a creep (`t_band` is the step)
    t_first = select(in_band, t_band, t_stop)
    q_first = select(in_band, q_rad + travel + ripple_q, q_stop)
    v_first = select(in_band, v_band, 0.0)
    accel_rest = select(in_band, accel_band, select(breaks, away, 0.0))
    rest1, rest2 = _viscous_integrals(decay, h_s - t_first)
    v_rest = (1.0 - decay * rest1) * v_first + rest1 * accel_rest + ripple_v
    q_rest = q_first + rest1 * v_first + rest2 * accel_rest
    keeps_on = select(in_band, False, keeps_on)
    return select(keeps_on, q_on, q_rest), select(keeps_on, v_on, v_rest)


def _band_phase(
    v_rad_s: Any, net_nm: Any, link: Any, h_s: float, coulomb_nm: Any, drive: Any
) -> tuple[Any, Any, Any, Any, Any, Any, Any]:
    """The motion of a link whose mean velocity is within the drive's ripple swing U,
    up to where `link_step` takes over: (whether it applies, for how long, the angle it
    travels, its mean velocity then, its acceleration after; the ripple's angle over
    the step and its velocity at the end, 0 where the band does not apply).

    The drive's ripple (7-20 Nm at 9 kHz against a few Nm of Coulomb friction) swings the
    link's velocity by U sin(w t) about its mean V, so that below |V| = U the velocity
    reverses every cycle and friction, averaged over a cycle, is f_c1 (2/pi) asin(V/U),
    not f_c1 sgn(V). A link that the step's mean torque n leaves within the Coulomb
    level creeps at the V* where that balances n for the whole step: the dither law
    V* = U sin(pi n / (2 f_c1)) (the viscous term's share from V* ~ U n / f_c1),
    reached at the rate the law's slope at V* gives (`_settling`). One that n drives
    beyond it crosses the band to its edge, with friction's mean over the crossing
    taken as f_c1 (1 + sV/U) / 2: the mean of its values at the two ends, with sV/U
    standing in for (2/pi) asin(sV/U) at the start (0.75 f_c1 against 0.67 from V =
    U/2; the crossing lasts microseconds where n is well beyond f_c1), and slides on
    from there. The actual velocity is V plus the ripple's
    (`drive`: `sim.actuators.drive_ripple`).

    The lane loop computes both branches for every lane: they share their two
    divisions, and `sin_half_pi` and `cos_half_pi` are polynomials."""
    inverse_inertia, decay = link[0], link[1]
    ripple_amplitude_nm = drive[0]
    swing, ripple_v0, ripple_v1, ripple_q = (
        drive[1] * inverse_inertia,
        drive[2] * inverse_inertia,
        drive[3] * inverse_inertia,
        drive[4] * inverse_inertia,
    )
    mean_v = v_rad_s - ripple_v0
    # the mean torque: the step's average less the ripple's, which moves the ripple's
    # velocity from ripple_v0 to ripple_v1
    mean_accel = net_nm * inverse_inertia - (ripple_v1 - ripple_v0) * (1.0 / h_s)
    friction_accel = coulomb_nm * inverse_inertia
    # a link whose torque with the ripple's peak stays within the Coulomb level sticks
    loosened = abs(mean_accel) + ripple_amplitude_nm * inverse_inertia > friction_accel
    in_band = (abs(mean_v) < swing) & (swing > LEAST_SWING_RAD_S) & (coulomb_nm > 0.0) & loosened
    band = select(in_band, swing, 1.0)  # U and f_c1 / D, 1 where the band does not apply
    friction_accel = select(in_band, friction_accel, 1.0)
    s = sign(mean_accel)
    # crossing out: U times the acceleration while in the band, n less friction's mean
    crossing_u = abs(mean_accel) * band - 0.5 * friction_accel * (band + s * mean_v)
    creeps = abs(mean_accel) < friction_accel
    # > 0 where it applies (|n| >= f_c1 and |V| < U), 1 where it does not
    crossing_u = select(creeps, 1.0, select(in_band, crossing_u, 1.0))
    per_all = 1.0 / (band * friction_accel * crossing_u)
    per_friction = band * crossing_u * per_all
    per_band = friction_accel * crossing_u * per_all
    ratio = mean_accel * per_friction  # n / f_c1
    held = select(creeps, ratio * (1.0 - decay * band * per_friction), 0.0)
    held = select(abs(held) < LAST_CREEP, held, sign(held) * LAST_CREEP)
    creep_v = band * sin_half_pi(held)  # V*
    width = cos_half_pi(held)  # sqrt(U^2 - V*^2) / U
    width = select(width > LEAST_WIDTH, width, LEAST_WIDTH)
    # creeping: relaxing towards V* at the rate of the law's slope there,
    # f_c1 (2/pi) / sqrt(U^2 - V*^2) over D, plus viscous decay
    steepness = friction_accel * per_band * PER_HALF_PI  # the rate times `width`
    settle, travel_time = _settling((decay * width + steepness) * h_s, width, h_s)
    # crossing: at `crossing` for (U - sV) U / X, where it reaches sU, or the whole step
    crossing = s * crossing_u * per_band
    t_out = (band - s * mean_v) * band * band * friction_accel * per_all
    t_out = select(t_out < h_s, t_out, h_s)
    t_band = select(creeps, h_s, t_out)
    travel = select(
        creeps,
        creep_v * h_s + (mean_v - creep_v) * travel_time,
        mean_v * t_out + 0.5 * crossing * t_out * t_out,
    )
    v_band = select(creeps, creep_v + (mean_v - creep_v) * settle, mean_v + crossing * t_out)
    accel_after = select(creeps, 0.0, mean_accel - s * friction_accel)
    return (
        in_band,
        t_band,
        travel,
        v_band,
        accel_after,
        select(in_band, ripple_q, 0.0),
        select(in_band, ripple_v1, 0.0),
    )


def _settling(scaled: Any, width: Any, h_s: float) -> tuple[Any, Any]:
    """exp(-x) and (1 - exp(-x)) / rate over a step h for x = rate h = scaled / width,
    with one division and none by `width` alone: exp(-x) as (1 + x / 1024)^-1024, ten
    squarings (within 2.7e-4 of it for every x >= 0 and 5e-6 for the x >= 9 the band
    mostly has; above it, so it never overshoots V*), and the integral as (1 - that) h /
    x (tests/test_drive_ripple.py). A relative error at large x matters: the rest of the
    gap to V* stays from step to step."""
    shifted = width + scaled * (1.0 / 2.0**SETTLING_SQUARINGS)  # width (1 + x / 1024)
    per_both = 1.0 / (shifted * scaled)
    settle = width * scaled * per_both  # 1 / (1 + x / 1024)
    for _ in range(SETTLING_SQUARINGS):
        settle = settle * settle
    return settle, (1.0 - settle) * h_s * width * shifted * per_both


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


def _compiled(function: Any, **callees: Any) -> Any:
    """`function` compiled for inlining into a kernel's IR (`jit_inline`), calling the
    compiled forms of `callees` where it calls them by name. Not an inlined overload:
    numba types one of those anew each time it resolves the call, three times for the
    joint kernel's one call of `_band_phase` (about 1.5 s of every kernel's compile, a
    quarter of it), an IR-inlined function once, with its caller."""
    return jit_inline(bind(function, "compiled", **callees))


# the plant's step as the joint kernel compiles it (arithmetic, selects and `sign`: every
# function compiles as it is)
compiled_link_step = _compiled(
    link_step,
    _viscous_integrals=_compiled(_viscous_integrals),
    _band_phase=_compiled(
        _band_phase,
        _settling=_compiled(_settling),
        sin_half_pi=_compiled(sin_half_pi),
        cos_half_pi=_compiled(cos_half_pi),
    ),
)
