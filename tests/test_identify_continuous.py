"""Identification from a log of a plant the project did not write, with the drive in it.

The log is the continuous plant of `tests.continuous_two_mass` (the two-mass drive of
eq. (26) in closed form, the link by a fine RK4 with every stop and breakaway located by
bisection) run by the robot's own PID along an excitation plan, with a hidden plant
(Coulomb and viscous friction, inertia scale, payload, command delay) and encoder noise
at the ends of the issue's range, 60 and 80 dB. The fit (the joint kernel, one physics
step a period) must recover every continuous parameter within the issue's 3 % and the
delay exactly.
"""

from __future__ import annotations

from unittest import mock

import numpy as np
import pytest

from gaintune.ident.fit import identify
from gaintune.ident.synthetic import synthetic_log
from gaintune.sim import arm
from gaintune.sim.scenario import Scenario
from tests.continuous_two_mass import TwoMassPhysics, passing_command
from tests.test_identify import ROBOT_GAINS, _truth, base
from tests.test_identify_running import FITTED, TOLERANCE, _plan

__all__ = ["base"]  # the fixture, shared with tests/test_identify.py

ORACLE_SUBSTEPS = 500  # 2 us: 55 RK4 steps per ripple cycle


@pytest.mark.slow
@pytest.mark.parametrize(("draw", "snr_db"), [(4, 60.0), (2, 80.0)])
def test_a_log_of_the_continuous_plant_with_its_drive_fits(
    base: Scenario, draw: int, snr_db: float
) -> None:
    assert base.actuator == "two_mass" and base.physics_substeps == 1  # the defaults
    truth, hidden = _truth(base, np.random.default_rng(draw), with_delay=True)
    as_arm = truth.replace(mode="arm", joints=[truth.joint])
    physics = TwoMassPhysics(as_arm, substeps=ORACLE_SUBSTEPS)
    with (
        mock.patch.object(arm, "physics_step", physics),
        mock.patch.object(arm, "actuator_step", passing_command),
    ):
        log = synthetic_log(as_arm, _plan(base), "pid", ROBOT_GAINS, snr_db=snr_db, seed=draw)
    assert physics.stops > 500  # friction stopped the joint, and the drive's ripple with it
    fit = identify(base, log, "pid", ROBOT_GAINS, (*FITTED, "delay"))
    for name in FITTED:
        assert fit.fitted[name].value == pytest.approx(hidden[name], rel=TOLERANCE), name
    assert fit.fitted["delay"].value == hidden["delay"]
