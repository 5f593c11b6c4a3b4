"""Identification's honest intervals and its acceptance gate, on logs the simulator made
from parameters the test draws: the 95 % intervals hold the truth in at least 85 % of
parameter-draws, a correct log passes the gate, and logs of a controller or gains other
than the ones the fit is told of are refused, the wrong gains' though their R^2 passes."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

from gaintune.cli import app
from gaintune.ident.excitation import make_plan
from gaintune.ident.fit import identify
from gaintune.ident.gate import MIN_R_SQUARED, GateError
from gaintune.ident.initial_state import RUNNING_HINT
from gaintune.ident.synthetic import synthetic_log, write_log
from gaintune.ident.uncertainty import hac_covariance, whiteness
from gaintune.sim.controllers import get_controller
from gaintune.sim.scenario import Scenario, load_scenario, scenario_from_mapping
from tests.robots.two_link import TwoLink
from tests.test_identify import _truth as hidden_plant

ROBOT_GAINS = {"kp": 300.0, "ki": 100.0, "kd": 20.0}
BAND_HZ = (1.0, 3.0)  # two periods of its low end in a 2 s plan, three in 3 s
COVERED = ["coulomb", "viscous", "inertia_scale", "payload_mass"]
DRAWS = 20
MIN_COVERAGE = 0.85


@pytest.fixture(scope="module")
def base(tmp_path_factory: pytest.TempPathFactory) -> Scenario:
    urdf = TwoLink().write(tmp_path_factory.mktemp("robot"))
    return scenario_from_mapping(
        {
            "name": "elbow",
            "robot": {"urdf": str(urdf)},
            "joint": "elbow",
            "home": [0.4, 0.0],
            "reference": {"kind": "step", "amplitude_rad": 0.3, "start_s": 0.1},
            "friction": {"feedforward_fraction": 0.0},
            "payload": None,
            "external_disturbance": None,
        }
    )


def _truth(base: Scenario, rng: np.random.Generator) -> tuple[Scenario, dict[str, float]]:
    """test_identify's hidden plants, at the base's delay."""
    truth, hidden = hidden_plant(base, rng, with_delay=False)
    del hidden["delay"]
    return truth, hidden


def test_the_whiteness_figures_tell_white_noise_from_a_coloured_residual() -> None:
    rng = np.random.default_rng(0)
    white = whiteness(rng.normal(size=4000))
    assert white.predictable_share < 0.02 and white.ljung_box_p > 0.01
    coloured = np.convolve(rng.normal(size=4000), np.ones(50) / 50, mode="same")  # 50 ms
    smooth = whiteness(coloured)
    assert smooth.predictable_share > 0.9 and smooth.ljung_box_p < 1e-6
    assert smooth.autocorrelation[0] > 0.95


def test_newey_west_widens_a_mean_s_interval_as_much_as_its_residual_is_coloured() -> None:
    """The mean of AR(1) noise (rho 0.9): its variance is (1 + rho) / (1 - rho) = 19
    times the white formula's; Newey-West's sandwich comes within 40 % of it, a white
    residual's within 10 % of the white formula."""
    rng = np.random.default_rng(1)
    n, rho = 20_000, 0.9
    shocks = rng.normal(size=n)
    ar = np.empty(n)
    ar[0] = shocks[0]
    for t in range(1, n):
        ar[t] = rho * ar[t - 1] + shocks[t]
    ones = np.ones((n, 1))
    for residual, inflation, tolerance in ((ar, (1 + rho) / (1 - rho), 0.4), (shocks, 1.0, 0.1)):
        covariance, _ = hac_covariance(ones, residual - residual.mean())
        white_variance = float(np.var(residual)) / n
        assert covariance[0, 0] / white_variance == pytest.approx(inflation, rel=tolerance)


def _coverage(base: Scenario, snr_db: float, noise_lag1: float) -> tuple[int, int]:
    """(parameter-draws inside their 95 % interval, parameter-draws) over DRAWS logs, each
    with its own hidden plant and its own noise."""
    plan = make_plan(
        base,
        "multisine",
        amplitude_rad=0.2,
        band_hz=BAND_HZ,
        duration_s=3.0,
        controller="pid",
        gains=ROBOT_GAINS,
    )
    inside = 0
    for draw in range(DRAWS):
        truth, hidden = _truth(base, np.random.default_rng(100 + draw))
        noise_seed = 1000 * int(snr_db) + draw
        log = synthetic_log(
            truth,
            plan.reference_rad,
            "pid",
            ROBOT_GAINS,
            snr_db=snr_db,
            seed=noise_seed,
            noise_lag1=noise_lag1,
        )
        fit = identify(base, log, "pid", ROBOT_GAINS, COVERED, starts=1)  # passes the gate
        inside += sum(
            fit.fitted[name].ci95_low <= hidden[name] <= fit.fitted[name].ci95_high
            for name in COVERED
        )
    return inside, DRAWS * len(COVERED)


@pytest.mark.slow
@pytest.mark.parametrize(
    ("snr_db", "noise_lag1"),
    [(80.0, 0.0), (60.0, 0.0), (70.0, 0.6)],
    ids=["80dB", "60dB", "70dB-coloured"],
)
def test_the_95_intervals_hold_the_truth_in_most_parameter_draws(
    base: Scenario, snr_db: float, noise_lag1: float
) -> None:
    """White noise at two levels, and a filtered sensor's coloured noise (lag-1
    correlation 0.6, where the textbook interval s^2 (J^T J)^-1 is about half as wide
    as it should be). Measured 2026-12-17, of 80 parameter-draws: 72 at 80 dB, 75 at
    60 dB, 69 coloured (the textbook intervals: 73, 75 and 53); 68 pass."""
    inside, draws = _coverage(base, snr_db, noise_lag1)
    assert inside >= MIN_COVERAGE * draws, f"{inside} of {draws} at {snr_db} dB"


@pytest.fixture(scope="module")
def scenario_file(base: Scenario, tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("scenario") / "elbow.yaml"
    path.write_text(yaml.safe_dump(base.model_dump(mode="json")))
    return path


# the controller and gains that ran on the robot, where the fit is told kp 300, ki 100,
# kd 20: the same, a derivative gain half as high again, and another controller
LOGS = {
    "correct": ("pid", ROBOT_GAINS),
    "wrong gains": ("pid", {**ROBOT_GAINS, "kd": 30.0}),
    "wrong controller": ("smc", get_controller("smc").defaults()),
}


@pytest.fixture(scope="module")
def logs(base: Scenario, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """Each of LOGS along the same 3 s multisine, at 70 dB, written as CSV."""
    plan = make_plan(
        base,
        "multisine",
        amplitude_rad=0.2,
        band_hz=BAND_HZ,
        duration_s=3.0,
        controller="pid",
        gains=ROBOT_GAINS,
    )
    truth, _ = _truth(base, np.random.default_rng(7))
    folder = tmp_path_factory.mktemp("logs")
    paths = {}
    for case, (controller, gains) in LOGS.items():
        paths[case] = folder / f"{case.replace(' ', '_')}.csv"
        log = synthetic_log(truth, plan.reference_rad, controller, gains, snr_db=70.0, seed=7)
        write_log(log, paths[case])
    return paths


def _identify(log: Path, scenario: Path, out: Path, *extra: str) -> tuple[int, list[str]]:
    """`gaintune identify` with the robot's kp 300, ki 100, kd 20: (exit code, lines)."""
    result = CliRunner().invoke(
        app,
        [
            "identify", str(log), "--scenario", str(scenario), "--fit", ",".join(COVERED),
            "--set", "kp=300", "--set", "ki=100", "--set", "kd=20", "--starts", "1",
            "--out", str(out), *extra,
        ],
    )  # fmt: skip
    return result.exit_code, [line for line in result.output.splitlines() if line.strip()]


def test_a_correct_log_passes_the_gate_and_its_file_records_the_checks(
    logs: dict[str, Path], scenario_file: Path, tmp_path: Path
) -> None:
    out = tmp_path / "calibrated.yaml"
    code, lines = _identify(logs["correct"], scenario_file, out)
    assert code == 0, lines
    assert any(line.startswith("checks: whiteness") for line in lines), lines
    calibration = load_scenario(out).calibration
    assert calibration is not None and calibration.forced == []
    assert set(calibration.checks) == {"r_squared", "whiteness", "validation"}
    assert all(check.passed for check in calibration.checks.values())
    assert calibration.checks["whiteness"].figure < 0.05  # white: about 20 / 2250
    assert calibration.checks["validation"].figure == pytest.approx(1.0, abs=0.1)
    assert calibration.fit_samples == 2250 and calibration.samples == 3000


@pytest.mark.parametrize("case", ["wrong gains", "wrong controller"])
def test_a_log_of_other_gains_or_another_controller_is_refused(
    base: Scenario, logs: dict[str, Path], scenario_file: Path, tmp_path: Path, case: str
) -> None:
    """Refused with one line per failed check, nothing written; the wrong gains' fit
    has an R^2 that the gate of R^2 alone let through."""
    out = tmp_path / "calibrated.yaml"
    code, lines = _identify(logs[case], scenario_file, out)
    assert code == 2, lines
    assert not out.exists()
    # after the progress lines, the heading, one line per failed check, then the hint
    # for a log cut from a running robot (which fails the same way replayed from rest)
    heading = next(i for i, line in enumerate(lines) if line.startswith("error: fit refused"))
    assert lines[-1] == RUNNING_HINT, lines
    failed_checks = [line.strip().split(":")[0] for line in lines[heading + 1 : -1]]
    assert "whiteness" in failed_checks, lines
    assert all(name in {"R^2", "whiteness", "validation"} for name in failed_checks), lines
    if case == "wrong gains":
        assert "R^2" not in failed_checks  # passed R^2 >= 0.9: what was written before


def test_a_forced_fit_is_written_and_says_what_it_failed(
    logs: dict[str, Path], scenario_file: Path, tmp_path: Path
) -> None:
    out = tmp_path / "forced.yaml"
    code, lines = _identify(logs["wrong gains"], scenario_file, out, "--force")
    assert code == 0, lines
    assert any(line.startswith("forced: whiteness") for line in lines), lines
    calibration = load_scenario(out).calibration
    assert calibration is not None
    assert [line.split(":")[0] for line in calibration.forced] == ["whiteness"]
    assert not calibration.checks["whiteness"].passed
    assert calibration.r_squared >= MIN_R_SQUARED


def test_the_library_raises_the_gate_s_error_unless_forced(
    base: Scenario, logs: dict[str, Path]
) -> None:
    from gaintune.ident.log import RobotLog, read_log

    log = read_log(logs["wrong controller"], base.step_s)
    assert isinstance(log, RobotLog)
    with pytest.raises(GateError, match=r"(?m)^  whiteness: .* predictable"):
        identify(base, log, "pid", ROBOT_GAINS, COVERED, starts=1)
