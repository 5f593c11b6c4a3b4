"""A link held by friction under the two-mass drive's ripple (`sim.physics._band_phase`),
open loop, against the continuous plant of `tests.continuous_two_mass` (the drive in
closed form, the link by RK4 at 1 us with every stop and breakaway located by bisection).

A held command leaves the drive ringing at 9 kHz; where the mean torque n is within the
Coulomb level f_c1 but the ripple's peak R carries the torque beyond it, the continuous
link slips a little every cycle: it creeps. The step's averaged friction gives the dither
law's creep, which holds where the ripple dominates friction (R several times f_c1) and
over-states the creep where the link sticks for part of every cycle (R about f_c1)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gaintune.sim.actuators import actuator_step, drive_ripple, two_mass
from gaintune.sim.physics import (
    _settling,
    cos_half_pi,
    link_coefficients,
    link_step,
    sin_half_pi,
)
from tests.continuous_two_mass import advance, drive_constants

H_S = 1e-3
INERTIA, COULOMB_NM, VISCOUS_NM_S = 0.35, 2.0, 0.8
STEPS = 300  # 0.3 s held: the ripple decays by a fifth (damping ratio 1.4e-5)
DRIVE = drive_constants("two_mass")
GAIN = DRIVE[0]  # eq. (26)'s DC gain, 0.625


def projects(command_nm: float, ringing_nm: float) -> float:
    """The angle after `STEPS` steps of the project's: the drive started ringing by
    `ringing_nm` of link torque about the held command's steady state."""
    act = two_mass(H_S).packed()
    link = link_coefficients(INERTIA, VISCOUS_NM_S, H_S)
    command = np.array([command_nm])
    x1, x2 = command + ringing_nm / GAIN, np.zeros(1)
    q, v = np.zeros(1), np.zeros(1)
    for _ in range(STEPS):
        average, weighted, x1_after, x2_after = actuator_step(act, x1, x2, command)
        drive = drive_ripple(act, command, (x1, x2), (x1_after, x2_after))
        q, v = link_step(q, v, average, weighted - average, link, H_S, COULOMB_NM, drive)
        x1, x2 = x1_after, x2_after
    return float(q[0])


def continuous(command_nm: float, ringing_nm: float) -> float:
    """The same in the continuous plant (no gravity, no disturbance)."""
    grid, table = np.array([0.0, 1.0]), np.zeros(2)
    q, v, e, de = 0.0, 0.0, ringing_nm / GAIN, 0.0
    for k in range(STEPS):
        period = (
            k * H_S, command_nm, e, de, DRIVE, 0.0, grid, table, np.zeros(8),
            INERTIA, COULOMB_NM, VISCOUS_NM_S,
        )  # fmt: skip
        q, v, e, de, _ = advance(q, v, H_S, 1000, period)
    return q


@pytest.mark.parametrize(
    ("mean_nm", "ripple_nm"),
    [(1.0, 10.0), (-1.5, 16.0)],  # R / f_c1 of 5 and 8: the ripple reverses the link
)
def test_a_link_within_the_coulomb_level_creeps_as_the_continuous_plant_does(
    mean_nm: float, ripple_nm: float
) -> None:
    creep = continuous(mean_nm / GAIN, ripple_nm)
    assert abs(creep) > 5e-5  # it moved: stuck, it would not
    # measured 8.0 % and 3.4 % over: the law's ratio to the continuous creep is about 0.92
    # at R / f_c1 = 4 (docs/architecture.md's table), tending to 1 as the ripple grows
    assert projects(mean_nm / GAIN, ripple_nm) == pytest.approx(creep, rel=0.1)


@pytest.mark.xfail(
    strict=True,
    reason=(
        "the dither law over-states the creep by 44-56 % where the ripple is 1.5-2.5 f_c1:"
        " the continuous link sticks for part of every cycle, which the cycle-averaged"
        " friction of a link that reverses every cycle does not see"
    ),
)
@pytest.mark.parametrize(("mean_nm", "ripple_nm"), [(0.625, 5.0), (1.5, 3.0)])
def test_where_the_link_sticks_for_part_of_each_cycle(mean_nm: float, ripple_nm: float) -> None:
    creep = continuous(mean_nm / GAIN, ripple_nm)
    assert projects(mean_nm / GAIN, ripple_nm) == pytest.approx(creep, rel=0.1)


def test_a_ripple_that_cannot_reach_the_coulomb_level_leaves_the_link_stuck() -> None:
    """0.3 Nm of mean torque and 1 Nm of ripple against 2 Nm: exactly still, both."""
    assert continuous(0.3 / GAIN, 1.0) == 0.0
    assert projects(0.3 / GAIN, 1.0) == 0.0


def test_the_polynomials_and_the_pade_form_are_within_their_stated_errors() -> None:
    x = np.linspace(-1.0, 1.0, 20001)
    assert np.abs(sin_half_pi(x) - np.sin(0.5 * math.pi * x)).max() <= 6e-7
    assert np.abs(cos_half_pi(x) - np.cos(0.5 * math.pi * x)).max() <= 7e-6
    rate = np.geomspace(1e-3, 1e8, 2000)  # 1/s, over a 1 ms step
    x = rate * H_S
    exact_time = -np.expm1(-x) / rate
    for width in (1e-4, 0.3, 1.0):  # the form takes x as scaled / width
        settle, travel_time = _settling(x * width, np.full_like(x, width), H_S)
        # it never overshoots V* (to rounding, where x is tiny)
        assert np.all((settle >= np.exp(-x) - 1e-12) & (settle <= 1.0))
        assert np.abs(settle - np.exp(-x)).max() <= 2.7e-4
        assert np.abs(settle - np.exp(-x))[x >= 9.0].max() <= 5e-6
        assert np.abs(travel_time - exact_time).max() <= 3e-4 * H_S
