"""ros2_pid against a line-by-line port of control_toolbox's Pid::compute_command
(release 6.3.0, control_toolbox/src/pid.cpp), fed the errors a closed-loop run recorded,
and its ros2_control export."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numba as nb
import numpy as np
import pytest
import yaml

from gaintune.cli import main
from gaintune.sim.controllers import GainError, get_controller
from gaintune.sim.controllers._base import Nominal, Sensed
from gaintune.sim.controllers.ros2_pid import EPSILON
from gaintune.sim.lanes import LANES, lane_plan
from gaintune.sim.plant import joint_plant_of
from gaintune.sim.runner import simulate
from gaintune.sim.scenario import Scenario
from gaintune.tuner.ros2_control import ros2_pid_parameters
from gaintune.tuner.space import GainOverride, search_space
from tests.conftest import ROOT

SPEC = get_controller("ros2_pid")
TAU_MAX = 30.0
H = 1e-3


@dataclass
class ControlToolboxPid:
    """compute_command(error, error_dot, dt_s), statement by statement; set_gains'
    default tracking time constant; std::clamp; is_zero with machine epsilon."""

    p: float
    i: float
    d: float
    u_max: float
    u_min: float
    i_max: float
    i_min: float
    strategy: str
    tracking_time_constant: float
    error_deadband: float
    i_term: float = 0.0

    def __post_init__(self) -> None:
        if self.strategy == "back_calculation":
            if is_zero(self.tracking_time_constant) and not is_zero(self.d) and not is_zero(self.i):
                self.tracking_time_constant = math.sqrt(self.d / self.i)
            elif is_zero(self.tracking_time_constant) and is_zero(self.d) and not is_zero(self.i):
                self.tracking_time_constant = self.p / self.i

    def compute_command(self, error: float, error_dot: float, dt_s: float) -> float:
        p_term = self.p * error
        d_term = self.d * error_dot
        is_error_in_deadband_zone = is_zero(error, self.error_deadband)
        cmd_unsat = p_term + self.i_term + d_term
        cmd = std_clamp(cmd_unsat, self.u_min, self.u_max)
        if not is_error_in_deadband_zone:
            if self.strategy == "back_calculation" and not is_zero(self.i):
                self.i_term += dt_s * (
                    self.i * error + 1 / self.tracking_time_constant * (cmd - cmd_unsat)
                )
            elif self.strategy == "conditional_integration":
                if not (not is_zero(cmd_unsat - cmd) and error * cmd_unsat > 0):
                    self.i_term += dt_s * self.i * error
            elif self.strategy == "none":
                self.i_term += dt_s * self.i * error
        self.i_term = std_clamp(self.i_term, self.i_min, self.i_max)
        return cmd


def is_zero(value: float, tolerance: float = EPSILON) -> bool:
    return abs(value) <= tolerance


def std_clamp(v: float, lo: float, hi: float) -> float:
    return lo if v < lo else (hi if hi < v else v)


@nb.njit(cache=False)
def drive(params, state, errors, error_dots, h, tau_max):  # type: ignore[no-untyped-def]
    """The compiled step of lane 0, fed e and e' (r = e, y = 0; rd = e', v = 0)."""
    out = np.empty((errors.size, 2))
    buffer = np.zeros((1, LANES))
    for k in range(errors.size):
        sensed = Sensed(0.0, 0.0, errors[k], error_dots[k], 0.0)
        nominal = Nominal(1.0, 0.0, 0.0, 0.0, tau_max)
        out[k, 0] = STEP(params, state, buffer, 0, 0, (False,), False, k * h, h, sensed, nominal)
        out[k, 1] = state[0, 0]
    return out


STEP = SPEC.step


def recorded_errors() -> tuple[np.ndarray, np.ndarray]:
    """e and e' from a closed-loop run that saturates (a square wave, 30 Nm limit), the
    rate by finite difference of the recording."""
    sc = Scenario(
        duration_s=2.0, reference={"kind": "square", "amplitude_rad": 0.4, "period_s": 1.0}
    )
    run = simulate(sc, "ros2_pid", {"p": 2000.0, "i": 4000.0, "d": 40.0}, record=True)
    assert run.error_rad is not None
    error = run.error_rad[0].astype(float)
    rate = np.diff(error, prepend=error[0]) / sc.step_s
    return error, rate


CASES = [
    {"antiwindup_strategy": 0.0},
    {"antiwindup_strategy": 1.0},
    {"antiwindup_strategy": 2.0},  # tracking time constant: sqrt(d / i)
    {"antiwindup_strategy": 2.0, "d": 0.1, "tracking_time_constant": 0.02},
    {"antiwindup_strategy": 1.0, "error_deadband": 0.01, "i_clamp_min": -5.0},
    # clamps beyond the 30 Nm limit act as the limit: the clamps the export writes
    {"antiwindup_strategy": 0.0, "i_clamp_max": 1e4, "i_clamp_min": -1e4},
]


@pytest.mark.parametrize("changes", CASES)
def test_step_is_control_toolbox_compute_command_to_the_bit(changes: dict[str, float]) -> None:
    """The compiled step against control_toolbox given the parameters the export writes."""
    gains = {**SPEC.defaults(), "p": 2000.0, "i": 4000.0, "d": 40.0, **changes}
    matrix = SPEC.gain_matrix(gains)
    plan = lane_plan(1)
    params = SPEC.params.pack(SPEC.prepare(SPEC.columns(matrix), H), plan)
    state = np.zeros((plan.n_chunks, SPEC.state.size * LANES))
    errors, rates = recorded_errors()
    ours = drive(params, state, errors, rates, H, TAU_MAX)
    exported = ros2_pid_parameters(gains, TAU_MAX)
    reference = ControlToolboxPid(
        exported["p"],
        exported["i"],
        exported["d"],
        exported["u_clamp_max"],
        exported["u_clamp_min"],
        exported["i_clamp_max"],
        exported["i_clamp_min"],
        exported["antiwindup_strategy"],
        exported["tracking_time_constant"],
        exported["error_deadband"],
    )
    expected = []
    for e, rate in zip(errors, rates, strict=True):
        expected.append((reference.compute_command(float(e), float(rate), H), reference.i_term))
    expected_array = np.array(expected)
    assert np.abs(expected_array[:, 0]).max() == TAU_MAX  # the run saturates: anti-windup acts
    if gains["i_clamp_max"] > TAU_MAX:  # the integral winds up to the limit, not beyond
        assert exported["i_clamp_max"] == TAU_MAX
        assert np.abs(expected_array[:, 1]).max() == TAU_MAX
    np.testing.assert_array_equal(ours, expected_array)


def test_the_strategy_must_be_one_of_three() -> None:
    with pytest.raises(Exception, match="antiwindup_strategy"):
        simulate(Scenario(duration_s=0.1), "ros2_pid", {"antiwindup_strategy": 1.5})


def test_export_writes_control_toolbox_names(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    study = tmp_path / "study.yaml"
    study.write_text(
        yaml.safe_dump(
            {
                "scenarios": [{"name": "s", "duration_s": 0.5, "torque_limit_nm": 30.0}],
                "controllers": ["ros2_pid"],
                "optimizer": {"particles": 2, "iterations": 1},
                "robustness": False,
                # a clamp tuned above the 30 Nm limit
                "search_space": {"ros2_pid": {"i_clamp_max": {"low": 100.0, "high": 1e4}}},
            }
        )
    )
    best = tmp_path / "best.yaml"
    assert main(["tune", str(study), "--controller", "ros2_pid", "--out", str(best)]) == 0
    tuned = yaml.safe_load(best.read_text())["gains"]["elbow_joint"]
    assert tuned["i_clamp_max"] >= 100.0
    names = {
        "p",
        "i",
        "d",
        "i_clamp_max",
        "i_clamp_min",
        "u_clamp_max",
        "u_clamp_min",
        "antiwindup_strategy",
        "tracking_time_constant",
        "error_deadband",
    }
    for node, joints_key in (
        ("joint_trajectory_controller", "joints"),
        ("pid_controller", "dof_names"),
    ):
        capsys.readouterr()
        assert main(["export", str(best), "--format", "ros2_control", "--node", node]) == 0
        params = yaml.safe_load(capsys.readouterr().out)[node]["ros__parameters"]
        assert params[joints_key] == ["elbow_joint"]
        gains = params["gains"]["elbow_joint"]
        assert set(gains) == names
        assert gains["p"] == tuned["p"] and gains["i"] == tuned["i"] and gains["d"] == tuned["d"]
        assert gains["u_clamp_max"] == 30.0 and gains["u_clamp_min"] == -30.0
        assert gains["i_clamp_max"] == 30.0  # the clamp in effect, never the tuned one
        assert gains["antiwindup_strategy"] == "conditional_integration"
    assert main(["export", str(best), "--format", "ros2_control", "--node", "nope"]) == 2


def test_i_and_d_may_be_zero_and_then_the_command_is_p_times_the_error() -> None:
    """JTC's default gains are 0 and PD is common: `i: 0` and `d: 0` are allowed (the
    declarations say so) and switch the terms off, so the command is clamp(p e)."""
    spec = get_controller("ros2_pid")
    assert spec.gain("i").zero and spec.gain("d").zero and not spec.gain("p").zero
    quiet = Scenario(duration_s=0.5, actuator="ideal", noise=None, reference={"kind": "step"})
    run = simulate(quiet, "ros2_pid", {"p": 40.0, "i": 0.0, "d": 0.0}, record=True)
    assert run.error_rad is not None and run.torque_nm is not None
    limit = float(joint_plant_of(quiet).inputs.tau_max_nm[0])
    # recordings are float32: the same to their precision, the error times p, clamped
    expected = np.clip(40.0 * run.error_rad[0].astype(float), -limit, limit)
    np.testing.assert_allclose(run.torque_nm[0], expected, rtol=1e-6, atol=1e-6)
    with pytest.raises(
        GainError, match=r"ros2_pid.i: 0.05 is outside its bounds \[0.1, 1e\+06\] or 0"
    ):
        simulate(quiet, "ros2_pid", {"i": 0.05})
    fixed = search_space(spec, {"i": GainOverride(fixed=0.0), "d": GainOverride(fixed=0.0)})
    assert fixed.names == ["p"] and fixed.to_gains(np.array([[0.5]]))[0, 1] == 0.0


def test_a_pd_tuned_with_i_fixed_at_zero_exports_i_zero(tmp_path: Path) -> None:
    """End to end: a study fixes `i: 0` (PD), the tuned file and its ros2_control export
    hold i = 0, as joint_trajectory_controller's own default has it."""
    study = tmp_path / "pd.yaml"
    scenarios = ROOT / "studies" / "scenarios"
    study.write_text(
        f"scenarios: [{scenarios / 'paper_nominal_square.yaml'}]\n"
        "controllers: [ros2_pid]\n"
        "optimizer: {name: pso, particles: 4, iterations: 2}\n"
        "search_space: {ros2_pid: {i: {fixed: 0}}}\n"
    )
    best = tmp_path / "pd_best.yaml"
    assert main(["tune", str(study), "--controller", "ros2_pid", "--out", str(best)]) == 0
    assert yaml.safe_load(best.read_text())["gains"]["elbow_joint"]["i"] == 0.0
    out = tmp_path / "pd_ros2.yaml"
    assert main(["export", str(best), "--format", "ros2_control", "--out", str(out)]) == 0
    exported = yaml.safe_load(out.read_text())["joint_trajectory_controller"]["ros__parameters"]
    assert exported["gains"]["elbow_joint"]["i"] == 0.0
