"""Excitation plans and identification on logs the simulator made from parameters the
test draws and hides: recovered within stated tolerances, and gains tuned on the
calibrated model as good on the truth as gains tuned on the truth."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

from gaintune.cli import app
from gaintune.ident.excitation import KINDS, ExcitationError, make_plan
from gaintune.ident.fit import FitError, identify
from gaintune.ident.log import LogError, RobotLog, read_log
from gaintune.ident.synthetic import synthetic_log
from gaintune.sim.runner import simulate
from gaintune.sim.scenario import Scenario, UrdfRobot, load_scenario, scenario_from_mapping
from tests.conftest import ROOT
from tests.robots.two_link import TwoLink

EXAMPLE = Path(__file__).resolve().parents[1] / "studies" / "examples" / "identify"
ELBOW = str(EXAMPLE / "scenarios" / "elbow.yaml")
ROBOT_GAINS = {"kp": 300.0, "ki": 100.0, "kd": 20.0}
ROBOT_SET = ["--set", "kp=300", "--set", "ki=100", "--set", "kd=20"]  # the example's robot
BAND_HZ = (0.5, 3.0)


@pytest.fixture(scope="module")
def base(tmp_path_factory: pytest.TempPathFactory) -> Scenario:
    folder = tmp_path_factory.mktemp("robot")
    urdf = TwoLink().write(folder)
    return scenario_from_mapping(
        {
            "name": "elbow",
            "robot": {"urdf": str(urdf)},
            "joint": "elbow",
            "home": [0.4, 0.0],
            "duration_s": 1.0,
            "reference": {"kind": "step", "amplitude_rad": 0.3, "start_s": 0.1},
            "friction": {"feedforward_fraction": 0.0},
            "payload": None,
            "external_disturbance": None,
        }
    )


@pytest.mark.parametrize("kind", KINDS)
def test_a_plan_stays_inside_the_joint_s_limits_when_simulated(base: Scenario, kind: str) -> None:
    """Checked here by an independent simulation of the written plan, and the requested
    amplitude is shrunk only as far as the speed limit needs (sines: A 2 pi f <= v)."""
    plan = make_plan(
        base,
        kind,  # type: ignore[arg-type]
        amplitude_rad=1.0,
        band_hz=BAND_HZ,
        duration_s=5.0,
        controller="pid",
        gains=ROBOT_GAINS,
    )
    limits = plan.limits
    assert plan.amplitude_rad < 1.0
    if kind != "steps":
        assert plan.amplitude_rad <= 0.9 * limits.velocity_rad_s / (2 * np.pi * BAND_HZ[1])
        assert plan.amplitude_rad >= 0.9 * 0.8 * limits.velocity_rad_s / (2 * np.pi * BAND_HZ[1])
    relative = plan.reference_rad - plan.home_rad
    assert relative[0] == pytest.approx(0.0, abs=1e-9)  # faded in: starts at home
    assert abs(relative[-1]) < 1e-6 * plan.amplitude_rad + 1e-12
    run = simulate(
        base.replace(duration_s=5.0, reference={"kind": "table", "position_rad": list(relative)}),
        "pid",
        ROBOT_GAINS,
        record=True,
    )
    q = run.position_rad[0]
    assert limits.lower_rad < q.min() and q.max() < limits.upper_rad
    assert np.abs(np.gradient(q, base.step_s)).max() <= limits.velocity_rad_s
    assert run.torque_nm is not None
    assert np.abs(run.torque_nm[0]).max() < limits.torque_nm
    assert run.metrics["saturated_fraction"][0] == 0.0


def test_a_band_beyond_what_the_plan_can_hold_is_refused(base: Scenario) -> None:
    with pytest.raises(ExcitationError, match="fewer than two periods"):
        make_plan(
            base,
            "chirp",
            amplitude_rad=0.1,
            band_hz=(0.1, 2.0),
            duration_s=5.0,
            controller="pid",
            gains=ROBOT_GAINS,
        )
    with pytest.raises(ExcitationError, match="LOW HIGH"):
        make_plan(
            base,
            "chirp",
            amplitude_rad=0.1,
            band_hz=(3.0, 2.0),
            duration_s=5.0,
            controller="pid",
            gains=ROBOT_GAINS,
        )


def _truth(
    base: Scenario, rng: np.random.Generator, with_delay: bool = True
) -> tuple[Scenario, dict[str, float]]:
    """A plant of hidden parameters drawn from `rng` (the base's delay unless `with_delay`)."""
    hidden = {
        "coulomb": float(rng.uniform(0.3, 2.0)),
        "viscous": float(rng.uniform(0.1, 1.0)),
        "inertia_scale": float(rng.uniform(0.8, 1.8)),
        "payload_mass": float(rng.uniform(0.2, 1.5)),
    }
    hidden["delay"] = float(rng.integers(0, 4) if with_delay else base.control_delay_steps)
    truth = base.replace(
        friction={
            "coulomb_nm": hidden["coulomb"],
            "viscous_nm_s": hidden["viscous"],
            "feedforward_fraction": 0.0,
        },
        inertia_scale=hidden["inertia_scale"],
        payload={"mass_kg": hidden["payload_mass"], "t_s": 0.0, "frame": "tool0"},
        control_delay_steps=int(hidden["delay"]),
    )
    return truth, hidden


# stated tolerances: 5 % for the continuous parameters, one control period for the delay
TOLERANCE = {"coulomb": 0.05, "viscous": 0.05, "inertia_scale": 0.05, "payload_mass": 0.05}


@pytest.mark.parametrize("draw", [11, 12])
def test_identify_recovers_hidden_parameters_at_the_paper_s_snr(base: Scenario, draw: int) -> None:
    rng = np.random.default_rng(draw)
    truth, hidden = _truth(base, rng)
    plan = make_plan(
        base,
        "multisine",
        amplitude_rad=0.2,
        band_hz=BAND_HZ,
        duration_s=4.0,
        controller="pid",
        gains=ROBOT_GAINS,
    )
    log = synthetic_log(truth, plan.reference_rad, "pid", ROBOT_GAINS, seed=draw)
    fit = identify(
        base, log, "pid", ROBOT_GAINS, [*TOLERANCE, "delay"], starts=2, max_delay_steps=3
    )
    for name, tolerance in TOLERANCE.items():
        assert fit.fitted[name].value == pytest.approx(hidden[name], rel=tolerance), name
        assert fit.fitted[name].ci95_low <= fit.fitted[name].value <= fit.fitted[name].ci95_high
    assert abs(fit.fitted["delay"].value - hidden["delay"]) <= 1.0
    assert fit.r_squared > 0.99


def test_at_a_noisier_snr_the_intervals_widen_and_hold_the_truth(base: Scenario) -> None:
    truth, hidden = _truth(base, np.random.default_rng(5))
    truth = truth.replace(control_delay_steps=0)
    plan = make_plan(
        base,
        "multisine",
        amplitude_rad=0.2,
        band_hz=BAND_HZ,
        duration_s=4.0,
        controller="pid",
        gains=ROBOT_GAINS,
    )
    names = ["viscous", "inertia_scale"]
    known = base.replace(
        friction={"coulomb_nm": hidden["coulomb"], "feedforward_fraction": 0.0},
        payload={"mass_kg": hidden["payload_mass"], "t_s": 0.0, "frame": "tool0"},
    )
    quiet = identify(
        known, synthetic_log(truth, plan.reference_rad, "pid", ROBOT_GAINS), "pid",
        ROBOT_GAINS, names, starts=1,
    )  # fmt: skip
    noisy = identify(
        known, synthetic_log(truth, plan.reference_rad, "pid", ROBOT_GAINS, snr_db=50.0), "pid",
        ROBOT_GAINS, names, starts=1,
    )  # fmt: skip
    for name in names:
        q, n = quiet.fitted[name], noisy.fitted[name]
        assert n.ci95_high - n.ci95_low > 10 * (q.ci95_high - q.ci95_low)
        assert n.ci95_low <= hidden[name] <= n.ci95_high, (name, n, hidden[name])


def test_gains_tuned_on_the_calibrated_model_score_as_well_on_the_truth(base: Scenario) -> None:
    """Within 5 % of gains tuned on the true plant, both scored on the truth; the
    uncalibrated model's gains for comparison."""
    from gaintune.tuner.spec import TuneSpec
    from gaintune.tuner.tuning import run_tuning

    truth, _ = _truth(base, np.random.default_rng(11))
    plan = make_plan(
        base,
        "multisine",
        amplitude_rad=0.2,
        band_hz=BAND_HZ,
        duration_s=4.0,
        controller="pid",
        gains=ROBOT_GAINS,
    )
    log = synthetic_log(truth, plan.reference_rad, "pid", ROBOT_GAINS, seed=3)
    calibrated = identify(
        base, log, "pid", ROBOT_GAINS, [*TOLERANCE, "delay"], starts=2, max_delay_steps=3
    ).scenario

    def tuned_on(scenario: Scenario) -> dict[str, float]:
        # a converged budget: with fewer iterations the swarm's path, not the model, decides
        step = (scenario.replace(name="step"),)
        return run_tuning(TuneSpec("pid", step, particles=30, iterations=40, seed=1)).best_gains

    def on_truth(gains: dict[str, float]) -> float:
        return float(simulate(truth, "pid", gains).objective[0])

    j_truth = on_truth(tuned_on(truth))
    j_calibrated = on_truth(tuned_on(calibrated))
    j_uncalibrated = on_truth(tuned_on(base))
    assert j_calibrated <= 1.05 * j_truth, (j_calibrated, j_truth)
    assert j_uncalibrated > 2.0 * j_truth  # what calibrating is for


def _write_csv(path: Path, header: str, rows: np.ndarray) -> None:
    np.savetxt(path, rows, delimiter=",", header=header, comments="", fmt="%.10g")


def _good_rows(n: int = 1000, step_s: float = 0.001) -> np.ndarray:
    t = np.arange(n) * step_s
    r = 0.1 * np.sin(2 * np.pi * t)
    return np.column_stack([t, r, r])


BAD_LOGS = {
    "time goes back": (lambda rows: rows.__setitem__((500, 0), 0.1), "line 502: time 't' does not"),
    "nan": (lambda rows: rows.__setitem__((300, 1), np.nan), "line 302: column 'q' is nan"),
    "too short": (None, "too short: 100 samples"),
    "no excitation": (lambda rows: rows.__setitem__((slice(None), 2), 0.0), "no excitation"),
    "wrong period": (lambda rows: rows.__setitem__((slice(None), 0), rows[:, 0] * 2), "steps by"),
}


@pytest.mark.parametrize("case", list(BAD_LOGS))
def test_a_bad_log_exits_2_with_one_line_and_writes_nothing(tmp_path: Path, case: str) -> None:
    change, message = BAD_LOGS[case]
    rows = _good_rows(100 if case == "too short" else 1000)
    if change is not None:
        change(rows)
    log = tmp_path / "log.csv"
    _write_csv(log, "t,q,r", rows)
    out = tmp_path / "calibrated.yaml"
    result = CliRunner().invoke(
        app,
        [
            "identify",
            str(log),
            "--scenario",
            ELBOW,
            "--out",
            str(out),
        ],
    )
    assert result.exit_code == 2, result.output
    lines = [line for line in result.output.splitlines() if line.strip()]
    assert len(lines) == 1 and message in lines[0], result.output
    assert not out.exists()


def test_a_log_without_a_reference_or_a_torque_says_what_is_missing(tmp_path: Path) -> None:
    rows = _good_rows()
    _write_csv(tmp_path / "x.csv", "time,angle", rows[:, :2])
    with pytest.raises(LogError, match="no column 'q'"):
        read_log(tmp_path / "x.csv", 0.001)
    _write_csv(tmp_path / "y.csv", "t,q,current", rows)
    with pytest.raises(LogError, match="no column 'r' .* or 'tau'"):
        read_log(tmp_path / "y.csv", 0.001)


def test_a_fit_that_cannot_explain_the_log_is_refused(tmp_path: Path) -> None:
    """The example's log fitted with viscous friction alone (its plant also has a
    payload, a heavier rotor and a delay): the error stays unexplained, nothing written."""
    out = tmp_path / "calibrated.yaml"
    result = CliRunner().invoke(
        app,
        [
            "identify", str(EXAMPLE / "log.csv"), "--scenario", ELBOW,
            *ROBOT_SET, "--fit", "viscous", "--starts", "1",
            "--out", str(out),
        ],
    )  # fmt: skip
    assert result.exit_code == 2, result.output
    assert "did not converge" in result.output and "R^2" in result.output
    assert not out.exists()


def test_an_unknown_parameter_is_named(base: Scenario) -> None:
    log = RobotLog("x", np.arange(1000) * 0.001, np.zeros(1000), np.linspace(0, 0.1, 1000))
    with pytest.raises(FitError, match="unknown parameter.*stiffness"):
        identify(base, log, "pid", ROBOT_GAINS, ["stiffness"])


def test_the_robot_s_gains_come_from_a_file_or_set_and_a_wrong_file_is_named(
    tmp_path: Path,
) -> None:
    scenario = ELBOW
    plan = ["--kind", "steps", "--band-hz", "0.5", "3", "--duration-s", "4"]
    gains = tmp_path / "gains.yaml"
    gains.write_text(yaml.safe_dump({"controller": "pid", "gains": ROBOT_GAINS}))
    runner = CliRunner()
    by_file = runner.invoke(
        app, ["excite", scenario, "--out", str(tmp_path / "a.csv"), *plan, "--gains", str(gains)]
    )
    by_set = runner.invoke(
        app, ["excite", scenario, "--out", str(tmp_path / "b.csv"), *plan, *ROBOT_SET]
    )
    assert by_file.exit_code == 0 and by_set.exit_code == 0, by_file.output + by_set.output
    assert (tmp_path / "a.csv").read_text() == (tmp_path / "b.csv").read_text()
    gains.write_text(yaml.safe_dump({"controller": "smc", "gains": {"c": 10.0}}))
    wrong = runner.invoke(
        app, ["excite", scenario, "--out", str(tmp_path / "c.csv"), "--gains", str(gains)]
    )
    assert wrong.exit_code == 2 and "holds smc gains, not pid" in wrong.output
    assert not (tmp_path / "c.csv").exists()


TORQUE_FIT = ["coulomb", "viscous", "inertia_scale", "payload_mass"]


@pytest.mark.parametrize(("draw", "kind"), [(11, "multisine"), (12, "chirp"), (13, "multisine")])
def test_a_torque_log_is_fitted_by_inverse_dynamics(base: Scenario, draw: int, kind: str) -> None:
    """The applied torque and the angle, from hidden parameters at the paper's SNR: each
    within 5 % by the regression (no simulation; the delay and actuator cannot be)."""
    from gaintune.ident.regression import identify_torque
    from gaintune.ident.synthetic import synthetic_torque_log

    ideal = base.replace(actuator="ideal")
    truth, hidden = _truth(ideal, np.random.default_rng(draw))
    truth = truth.replace(control_delay_steps=0)
    plan = make_plan(
        ideal,
        kind,  # type: ignore[arg-type]
        amplitude_rad=0.2,
        band_hz=BAND_HZ,
        duration_s=4.0,
        controller="pid",
        gains=ROBOT_GAINS,
    )
    log = synthetic_torque_log(truth, plan.reference_rad, "pid", ROBOT_GAINS, seed=draw)
    fit = identify_torque(ideal, log, TORQUE_FIT)
    for name in TORQUE_FIT:
        assert fit.fitted[name].value == pytest.approx(hidden[name], rel=0.05), name
    assert fit.r_squared > 0.99
    assert fit.scenario.calibration is not None
    assert fit.scenario.calibration.matched == "torque"
    with pytest.raises(FitError, match="cannot determine it"):
        identify_torque(ideal, log, ["delay"])


def torque_log_csv(tmp_path: Path, base: Scenario) -> tuple[Scenario, Path]:
    """(the base with the ideal actuator, a torque log of a hidden plant on it as CSV)."""
    from gaintune.ident.synthetic import synthetic_torque_log

    ideal = base.replace(actuator="ideal")
    truth, _ = _truth(ideal, np.random.default_rng(4))
    plan = make_plan(
        ideal,
        "chirp",
        amplitude_rad=0.2,
        band_hz=BAND_HZ,
        duration_s=4.0,
        controller="pid",
        gains=ROBOT_GAINS,
    )
    log = synthetic_torque_log(
        truth.replace(control_delay_steps=0), plan.reference_rad, "pid", ROBOT_GAINS
    )
    path = tmp_path / "tau.csv"
    table = np.column_stack([log.time_s, log.position_rad, log.torque_nm])
    np.savetxt(path, table, delimiter=",", header="t,q,tau", comments="", fmt="%.10g")
    return ideal, path


def test_a_torque_log_through_the_command_line(tmp_path: Path, base: Scenario) -> None:

    ideal, path = torque_log_csv(tmp_path, base)
    scenario = tmp_path / "base.yaml"
    scenario.write_text(yaml.safe_dump(ideal.model_dump(mode="json")))
    out = tmp_path / "calibrated.yaml"
    result = CliRunner().invoke(
        app,
        [
            "identify", str(path), "--scenario", str(scenario), "--fit", ",".join(TORQUE_FIT),
            "--out", str(out), "--plot", str(tmp_path / "fit.png"),
        ],
    )  # fmt: skip
    assert result.exit_code == 0, result.output
    assert "inverse dynamics" in result.output and out.exists()
    assert load_scenario(out).calibration is not None
    refused = CliRunner().invoke(
        app, ["identify", str(path), "--scenario", str(scenario), "--fit", "delay"]
    )
    assert refused.exit_code == 2 and "cannot determine it" in refused.output


@pytest.mark.parametrize("urdf_written", ["absolute", "beside"])
def test_a_calibrated_scenario_finds_its_robot_after_its_folder_moved(
    tmp_path: Path, urdf_written: str
) -> None:
    """An absolute URDF path stays absolute; a robot beside the scenario stays beside it
    (relative). Either way the moved file's robot is a file that exists, and its log is
    the one that moved with it."""
    from gaintune.calibrated_file import absolute_paths_written, portable
    from gaintune.tuner.best_gains import dump_yaml

    example = ROOT / "studies" / "examples" / "identify"
    robots, work = tmp_path / "robots", tmp_path / "work"
    robots.mkdir()
    work.mkdir()
    shutil.copy(example / "arm.urdf", robots / "arm.urdf")
    shutil.copy(example / "log.csv", work / "log.csv")
    urdf = str(robots / "arm.urdf")
    if urdf_written == "beside":
        shutil.copy(example / "arm.urdf", work / "arm.urdf")
        urdf = "arm.urdf"
    text = (example / "scenarios" / "calibrated.yaml").read_text()
    text = text.replace("urdf: ../arm.urdf", f"urdf: {urdf}").replace("../log.csv", "log.csv")
    (work / "fitted.yaml").write_text(text)
    written = absolute_paths_written(work / "fitted.yaml", Path("log.csv"))  # as given
    fitted = load_scenario(work / "fitted.yaml")
    assert fitted.calibration is not None  # identify records the log as the user named it
    log = fitted.calibration.model_copy(update={"log": str(work / "log.csv")})
    document = portable(fitted.replace(calibration=log), work, written)
    (work / "calibrated.yaml").write_text(dump_yaml(document))
    (tmp_path / "moved" / "deeper").mkdir(parents=True)  # a relative ../robots would miss
    moved = Path(shutil.move(work, tmp_path / "moved" / "deeper" / "work"))
    again = load_scenario(moved / "calibrated.yaml")
    assert isinstance(again.robot, UrdfRobot)
    expected = robots / "arm.urdf" if urdf_written == "absolute" else moved / "arm.urdf"
    assert Path(again.robot.urdf) == expected.resolve() and expected.is_file()
    assert document["calibration"]["log"] == "log.csv"  # relative: it moved along


def test_a_noisy_torque_log_does_not_bias_the_inertia_low(base: Scenario) -> None:
    """At 70 dB of position noise the twice-differenced angle is mostly noise above the
    band: unfiltered, the regression put the inertia scale 40 % low; with the same
    low-pass on both sides it lands within 3 % (`benchmarks/torque_bias.py`)."""
    from gaintune.ident.regression import identify_torque
    from gaintune.ident.synthetic import synthetic_torque_log

    ideal = base.replace(actuator="ideal")
    truth, hidden = _truth(ideal, np.random.default_rng(21))
    truth = truth.replace(control_delay_steps=0)
    plan = make_plan(
        ideal,
        "multisine",
        amplitude_rad=0.2,
        band_hz=BAND_HZ,
        duration_s=6.0,
        controller="pid",
        gains=ROBOT_GAINS,
    )
    log = synthetic_torque_log(truth, plan.reference_rad, "pid", ROBOT_GAINS, snr_db=70.0)
    fit = identify_torque(ideal, log, TORQUE_FIT)
    assert fit.fitted["inertia_scale"].value == pytest.approx(hidden["inertia_scale"], rel=0.03)
    assert fit.fitted["payload_mass"].value == pytest.approx(hidden["payload_mass"], rel=0.03)
