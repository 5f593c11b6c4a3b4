"""The plant's own update, written once for both modes: the link's implicit friction step
(eq. (27)) and the divergence guard that parks a run which left its bounds.

Each function is plain Python over `select` and `sign`, which take floats inside the
compiled joint kernel (`sim.kernel` compiles them with `jit_inline`; numba lowers both to
selects, so the loop over a chunk's lanes still vectorises) and NumPy arrays in the arm
loop (`sim.arm`, every joint of every sample at once). The actuator between command and
link is `sim.actuators.actuator_step`, written the same way.
"""

from __future__ import annotations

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


def friction_step(
    v: Any, tau_net_nm: Any, inertia: Any, h_s: float, coulomb_nm: Any, viscous_nm_s: Any
) -> Any:
    """Velocity after one implicit step of D v' = tau_net - coulomb sgn(v') - viscous v'
    (eq. (27)): the link sticks while static friction can balance the step's impulse.

    The arm passes the rigid-body velocity with the step's acceleration already in it
    (`v + h a`) and no net torque: the same impulse, D v_free / h."""
    impulse = inertia * v / h_s + tau_net_nm
    slip = (impulse - coulomb_nm * sign(impulse)) / (inertia / h_s + viscous_nm_s)
    return select(abs(impulse) <= coulomb_nm, 0.0, slip)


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
