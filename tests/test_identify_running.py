"""Logs cut from a running robot (`identify --start running`): one that starts holding a
pose against gravity with the integrator carrying the load, one that starts in the
middle of a motion while still recovering from the release, and one that starts still
recovering from a push, the integrator carrying the push the joint no longer meets.
Replayed as they start they fit as well as a log from rest; replayed from rest they are
refused, with the hint."""

from __future__ import annotations

from pathlib import Path
from unittest import mock

import numpy as np
import pytest
from typer.testing import CliRunner

from gaintune.cli import app
from gaintune.ident.excitation import make_plan
from gaintune.ident.fit import identify
from gaintune.ident.gate import GateError
from gaintune.ident.initial_state import log_start
from gaintune.ident.log import RobotLog
from gaintune.ident.synthetic import synthetic_log, write_log
from gaintune.sim import arm
from gaintune.sim.scenario import Scenario, load_scenario
from tests.continuous_plant import ContinuousPhysics, TorquePulse
from tests.test_identify import BAND_HZ, ROBOT_GAINS, ROBOT_SET, _truth, base

__all__ = ["base"]  # the fixture, shared with tests/test_identify.py

FITTED = ("coulomb", "viscous", "inertia_scale", "payload_mass")
TOLERANCE = 0.03  # the issue's: every fitted parameter within 3 %
SNR_DB = 70.0  # a real joint encoder's, between the 60 and 80 dB
HOLD_OFFSET_RAD = 0.25
MID_MOTION_CUT_S = 1.0
# 10 Nm against the joint from 0.2 s into the plan, released 20 ms before the cut
PUSH = TorquePulse(torque_nm=10.0, start_s=0.2, end_s=0.98)


def _cut(log: RobotLog, seconds: float, step_s: float) -> RobotLog:
    """The log from `seconds` on, its clock restarted: what a recording started then holds."""
    k = round(seconds / step_s)
    return RobotLog(
        log.path, log.time_s[k:] - log.time_s[k], log.position_rad[k:], log.reference_rad[k:]
    )


def _plan(base: Scenario) -> np.ndarray:
    return make_plan(
        base,
        "multisine",
        amplitude_rad=0.2,
        band_hz=BAND_HZ,
        duration_s=4.0,
        controller="pid",
        gains=ROBOT_GAINS,
    ).reference_rad


def _running_logs(base: Scenario, draw: int) -> tuple[dict[str, RobotLog], dict[str, float]]:
    """The hidden plant's logs: 1.5 s into a 2 s hold 0.25 rad off home before the plan
    (the integrator still loading against gravity), and 1 s into the plan (still
    recovering from the release at its start)."""
    truth, hidden = _truth(base, np.random.default_rng(draw), with_delay=False)
    plan = _plan(base)
    held = np.concatenate([np.full(2000, plan[0] + HOLD_OFFSET_RAD), plan])
    logs = {
        "holding": synthetic_log(truth, held, "pid", ROBOT_GAINS, snr_db=SNR_DB, seed=draw),
        "mid-motion": synthetic_log(truth, plan, "pid", ROBOT_GAINS, snr_db=SNR_DB, seed=draw),
    }
    cut_s = {"holding": 1.5, "mid-motion": MID_MOTION_CUT_S}
    return {k: _cut(log, cut_s[k], base.step_s) for k, log in logs.items()}, hidden


def _pushed_log(base: Scenario, draw: int) -> tuple[RobotLog, dict[str, float]]:
    """The mid-motion log, but of the continuous plant (`tests.continuous_plant`, whose
    actuator is the ideal one: `base`'s must be) pushed by `PUSH` before the cut."""
    truth, hidden = _truth(base, np.random.default_rng(draw), with_delay=False)
    as_arm = truth.replace(mode="arm", joints=[truth.joint])
    with mock.patch.object(arm, "physics_step", ContinuousPhysics(as_arm, PUSH)):
        log = synthetic_log(as_arm, _plan(base), "pid", ROBOT_GAINS, snr_db=SNR_DB, seed=draw)
    return _cut(log, MID_MOTION_CUT_S, base.step_s), hidden


def _assert_fits_as_it_starts(base: Scenario, log: RobotLog, hidden: dict[str, float]) -> None:
    """Fitted running within the tolerance; refused at rest, by its whiteness, with the hint."""
    fit = identify(base, log, "pid", ROBOT_GAINS, FITTED, starts=1, start="running")
    for name in FITTED:
        assert fit.fitted[name].value == pytest.approx(hidden[name], rel=TOLERANCE), name
    assert fit.scenario.initial_state is None  # the nuisance stays in the record
    assert fit.scenario.calibration is not None
    assert "initial_command" in fit.scenario.calibration.fitted
    with pytest.raises(GateError, match="--start running") as refused:
        identify(base, log, "pid", ROBOT_GAINS, FITTED, starts=1)
    assert "whiteness" in str(refused.value)


@pytest.mark.slow
@pytest.mark.parametrize("case", ["holding", "mid-motion"])
def test_a_log_of_a_running_robot_fits_replayed_as_it_starts(base: Scenario, case: str) -> None:
    logs, hidden = _running_logs(base, draw=21)
    _assert_fits_as_it_starts(base, logs[case], hidden)


@pytest.mark.slow
def test_a_log_still_recovering_from_a_push_fits_replayed_as_it_starts(base: Scenario) -> None:
    ideal = base.replace(actuator="ideal")  # the continuous plant's
    log, hidden = _pushed_log(ideal, draw=21)
    _, velocity_rad_s = log_start(log, ideal.step_s)
    reference_rad_s = (log.reference_rad[1] - log.reference_rad[0]) / ideal.step_s
    # nearly still where the reference moves at 0.51 rad/s (measured 0.48 apart; unpushed,
    # 0.06): the log starts recovering
    assert abs(velocity_rad_s - reference_rad_s) > 0.3
    _assert_fits_as_it_starts(ideal, log, hidden)


@pytest.mark.slow
def test_identify_start_running_from_the_command_line(base: Scenario, tmp_path: Path) -> None:
    logs, hidden = _running_logs(base, draw=22)
    write_log(logs["holding"], tmp_path / "log.csv")
    (tmp_path / "base.yaml").write_text(base.model_dump_json())
    common = ["identify", str(tmp_path / "log.csv"), "--scenario", str(tmp_path / "base.yaml")]
    fit = ["--fit", ",".join(FITTED), "--starts", "1", *ROBOT_SET]
    result = CliRunner().invoke(
        app, [*common, *fit, "--start", "running", "--out", str(tmp_path / "c.yaml")]
    )
    assert result.exit_code == 0, result.output
    assert "initial_command" in result.output
    calibrated = load_scenario(tmp_path / "c.yaml")
    assert calibrated.inertia_scale == pytest.approx(hidden["inertia_scale"], rel=TOLERANCE)
    assert calibrated.initial_state is None
    wrong = CliRunner().invoke(app, [*common, "--start", "moving"])
    assert wrong.exit_code == 2
    assert wrong.output.strip() == "error: --start: 'moving' is not rest or running"
