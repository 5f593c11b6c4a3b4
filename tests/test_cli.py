"""The command line: JSON keys, plots, recorded metrics and clean user errors."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from gaintune.cli import main
from tests.conftest import ROOT, SCENARIOS

SQUARE = str(SCENARIOS / "paper_nominal_square.yaml")
JSON_KEYS = {
    "rise_time_s",
    "overshoot_pct",
    "settling_time_s",
    "steady_state_error_deg",
    "max_steady_error_deg",
    "rms_error_deg",
    "objective",
    "success",
}


def run_json(capsys: pytest.CaptureFixture[str], *args: str) -> dict[str, object]:
    assert main(list(args)) == 0
    return json.loads(capsys.readouterr().out)  # type: ignore[no-any-return]


def test_simulate_json_has_the_stable_keys(capsys: pytest.CaptureFixture[str]) -> None:
    out = run_json(capsys, "simulate", "--scenario", SQUARE, "--controller", "smc", "--json")
    assert JSON_KEYS <= set(out)
    assert out["success"] is True


def test_set_and_gains_file_override_defaults(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    base = run_json(capsys, "simulate", "--scenario", SQUARE, "--controller", "pid", "--json")
    changed = run_json(
        capsys, "simulate", "--scenario", SQUARE, "--controller", "pid", "--set", "kp=900", "--json"
    )
    assert changed["objective"] != base["objective"]
    gains = tmp_path / "best.yaml"
    gains.write_text("controller: pid\ngains:\n  elbow_joint: {kp: 900.0}\n")
    from_file = run_json(
        capsys,
        "simulate",
        "--scenario",
        SQUARE,
        "--controller",
        "pid",
        "--gains",
        str(gains),
        "--json",
    )
    assert from_file == changed


@pytest.mark.slow
def test_plot_is_written(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    out = tmp_path / "response.png"
    assert main(["simulate", "--scenario", SQUARE, "--controller", "all", "--plot", str(out)]) == 0
    assert out.stat().st_size > 10_000
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_metrics_of_a_recorded_csv(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    t = np.arange(0.0, 3.0, 1e-3)
    ref = np.where(t < 0.5, 0.0, 1.0)
    y = np.where(t < 0.5, 0.0, 1.0 - np.exp(-(t - 0.5) / 0.2))
    path = tmp_path / "log.csv"
    np.savetxt(path, np.column_stack([t, ref, y]), delimiter=",", header="t,ref,y", comments="")
    out = run_json(capsys, "metrics", "--csv", str(path), "--json")
    assert out["rise_time_s"] == pytest.approx(0.2 * np.log(10.0), abs=2e-3)
    assert out["overshoot_pct"] == 0.0


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["simulate", "--scenario", "missing.yaml", "--controller", "pid"], "no such file"),
        (["simulate", "--scenario", SQUARE, "--controller", "lqr"], "not registered"),
        (
            ["simulate", "--scenario", SQUARE, "--controller", "pid", "--set", "kp=-3"],
            "pid.kp: -3 is outside",
        ),
        (["simulate", "--scenario", SQUARE, "--controller", "pid", "--set", "kp=nan"], "finite"),
        (["simulate", "--scenario", SQUARE, "--controller", "pid", "--set", "kp"], "name=value"),
        (["metrics", "--csv", "missing.csv"], "no such file"),
    ],
)
def test_user_errors_exit_2_with_a_message(
    args: list[str], message: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(args) == 2
    assert message in capsys.readouterr().err


@pytest.mark.slow
def test_bad_files_give_a_message_and_no_traceback(tmp_path: Path) -> None:
    scenario = tmp_path / "bad.yaml"
    scenario.write_text("duration_s: -2\nrobot: ur5\n")
    csv = tmp_path / "bad.csv"
    csv.write_text("t,ref\n0,1\n")
    env = {**os.environ, "COLUMNS": "200"}
    for args, message in [
        (["simulate", "--scenario", str(scenario), "--controller", "pid"], "duration_s"),
        (["metrics", "--csv", str(csv)], "missing column(s) y"),
    ]:
        proc = subprocess.run(
            [sys.executable, "-m", "gaintune", *args],
            cwd=ROOT,
            capture_output=True,
            text=True,
            env=env,
            timeout=120,
        )
        assert proc.returncode == 2
        assert message in proc.stderr
        assert "Traceback" not in proc.stderr + proc.stdout


@pytest.mark.parametrize("command", ["simulate", "excite", "identify"])
def test_a_gains_file_of_another_controller_is_refused_by_every_command(
    command: str, capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    gains = tmp_path / "pid.yaml"
    gains.write_text("controller: pid\ngains:\n  elbow_joint: {kp: 900.0}\n")
    example = ROOT / "studies" / "examples" / "identify"
    args = {
        "simulate": ["simulate", "--scenario", SQUARE],
        "excite": [
            "excite",
            str(example / "scenarios/elbow.yaml"),
            "--out",
            str(tmp_path / "r.csv"),
        ],
        "identify": [
            "identify",
            str(example / "log.csv"),
            "--scenario",
            str(example / "scenarios/elbow.yaml"),
        ],
    }[command]
    assert main([*args, "--controller", "smc", "--gains", str(gains)]) == 2
    assert "--gains: the file holds pid gains, not smc gains" in capsys.readouterr().err
    assert not (tmp_path / "r.csv").exists()
