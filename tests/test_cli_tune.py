"""`gaintune tune`, `batch` and `export` as a user runs them."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from gaintune.cli import main
from gaintune.sim.scenario import Scenario
from gaintune.tune_commands import arm_caption, joint_table
from gaintune.tuner.study import load_study
from gaintune.tuner.tuning import run_tuning
from tests.conftest import ROOT
from tests.server import wait_until
from tests.tuner.test_tuning import STUDY


@pytest.fixture
def study_file(tmp_path: Path) -> Path:
    path = tmp_path / "tiny.yaml"
    path.write_text(yaml.safe_dump(STUDY))
    return path


def test_tune_writes_a_yaml_that_simulate_reproduces(
    study_file: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "smc.yaml"
    assert (
        main(
            ["tune", str(study_file), "--controller", "smc", "--iterations", "3", "--out", str(out)]
        )
        == 0
    )
    document = yaml.safe_load(out.read_text())
    assert document["controller"] == "smc"
    assert document["provenance"]["iterations_done"] == 3
    capsys.readouterr()
    assert main(["simulate", "--gains", str(out), "--json"]) == 0
    again = json.loads(capsys.readouterr().out)
    assert again == {name: entry["metrics"] for name, entry in document["scenarios"].items()}


def test_export_to_ros2_control_refuses_another_law_saying_what_to_tune(
    study_file: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """pid (a filtered derivative, friction feedforward) and the other laws are not
    control_toolbox's PID: exit 2, one line saying why and the command that tunes
    ros2_pid, and no file written (ros2_pid's own export: tests/test_ros2_pid.py)."""
    pid, smc = tmp_path / "pid.yaml", tmp_path / "smc.yaml"
    for name, path in (("pid", pid), ("smc", smc)):
        tune = ["tune", str(study_file), "--controller", name, "--iterations", "1"]
        assert main([*tune, "--out", str(path)]) == 0
    capsys.readouterr()
    out = tmp_path / "ros2.yaml"
    assert main(["export", str(pid), "--format", "ros2_control", "--out", str(out)]) == 2
    captured = capsys.readouterr()
    assert captured.out == "" and not out.exists()
    assert captured.err.count("\n") == 1  # one line, however long
    assert captured.err == (
        f"error: {pid}: pid gains do not export to ros2_control: pid's law (a filtered "
        "derivative and friction feedforward) is not control_toolbox's PID, which ros2_control "
        "runs; tune ros2_pid instead: gaintune tune STUDY.yaml --controller ros2_pid --out "
        "ros2_pid.yaml (STUDY.yaml: the study 'tiny')\n"
    )
    assert main(["export", str(smc), "--format", "ros2_control", "--ros-distro", "kilted"]) == 2
    assert "smc gains do not export to ros2_control" in capsys.readouterr().err
    assert main(["export", str(pid)]) == 0  # the native YAML is still the file itself
    assert yaml.safe_load(capsys.readouterr().out)["controller"] == "pid"


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--controller", "lqr"], "not registered"),
        (["--controller", "pid", "--optimizer", "annealing"], "optimizers: pso"),
        (["--controller", "pid", "--iterations", "0"], "iterations"),
        (["--controller", "pid", "--resume"], "no checkpoint"),
    ],
)
def test_tune_user_errors_exit_2(
    args: list[str],
    message: str,
    study_file: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    assert main(["tune", str(study_file), *args, "--out", str(tmp_path / "x.yaml")]) == 2
    assert message in capsys.readouterr().err


def test_bad_study_file_exits_2_naming_file_and_field(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump({**STUDY, "optimizer": {"particles": -4}}))
    assert main(["tune", str(bad), "--controller", "pid", "--out", str(tmp_path / "o.yaml")]) == 2
    err = capsys.readouterr().err
    assert "bad.yaml" in err and "optimizer.particles" in err


@pytest.mark.slow
def test_ctrl_c_stops_cleanly_and_resume_equals_an_uninterrupted_run(
    study_file: Path, tmp_path: Path
) -> None:
    out = tmp_path / "dosmc.yaml"
    checkpoint = tmp_path / "dosmc.yaml.checkpoint"
    args = [
        sys.executable,
        "-m",
        "gaintune",
        "tune",
        str(study_file),
        "--controller",
        "dosmc",
        "--iterations",
        "150",
        "--particles",
        "48",
        "--out",
        str(out),
    ]
    proc = subprocess.Popen(
        args,
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, "COLUMNS": "200"},
    )
    try:  # the first checkpoint: the run is under way, with something to resume from
        wait_until(lambda: checkpoint.exists() or proc.poll() is not None, "a checkpoint", 120)
    except AssertionError:
        proc.kill()
        raise
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 130, stderr
    assert "stopped after iteration" in stdout and "--resume" in stdout
    stopped = yaml.safe_load(out.read_text())
    assert stopped["provenance"]["stopped_early"] is True
    assert stopped["provenance"]["iterations_done"] < 150
    resumed = subprocess.run(
        [*args, "--resume"], cwd=ROOT, capture_output=True, text=True, timeout=300
    )
    assert resumed.returncode == 0, resumed.stderr
    final = yaml.safe_load(out.read_text())
    whole = run_tuning(load_study(study_file).tune_spec("dosmc", iterations=150, particles=48))
    assert final["gains"]["elbow_joint"] == whole.best_gains
    assert final["objective"] == whole.best_objective
    assert [h["best_objective"] for h in final["history"]] == [
        h.best_objective for h in whole.history
    ]


@pytest.mark.slow
def test_batch_writes_yamls_plots_and_summary(study_file: Path, tmp_path: Path) -> None:
    out = tmp_path / "results"
    assert main(["batch", str(study_file), "--out", str(out), "--iterations", "2"]) == 0
    folder = out / "tiny"
    for controller in ("pid", "smc", "ladrc", "dosmc"):
        assert (
            yaml.safe_load((folder / f"{controller}.yaml").read_text())["controller"] == controller
        )
    summary = json.loads((out / "summary.json").read_text())
    assert set(summary["tiny"]) == {"pid", "smc", "ladrc", "dosmc"}
    assert set(summary["tiny"]["dosmc"]["scenarios"]) == {"step", "disturbed"}
    for png in ("convergence.png", "responses_step.png", "responses_disturbed.png"):
        assert (folder / png).read_bytes()[:4] == b"\x89PNG"


def test_dry_run_prints_the_jobs_cost_in_physics_steps_and_runs_nothing(tmp_path: Path) -> None:
    """The service's figure (tests/api/test_hostile.py: (4 x 3 + 1) x 1000 steps),
    from the command line: 0.5 s at 1 kHz with 2 sub-steps, one held-out run."""
    study = tmp_path / "small.yaml"
    scenario = {"name": "small", "duration_s": 0.5, "physics_substeps": 2}
    study.write_text(
        yaml.safe_dump(
            {
                "scenarios": [scenario],
                "validation": [{**scenario, "name": "held-out"}],
                "optimizer": {"name": "pso", "particles": 4, "iterations": 3},
                "robustness": False,
            }
        )
    )
    out = tmp_path / "gains.yaml"
    from typer.testing import CliRunner

    from gaintune.cli import app

    result = CliRunner().invoke(
        app, ["tune", str(study), "--controller", "pid", "--out", str(out), "--dry-run"]
    )
    assert result.exit_code == 0, result.output
    text = " ".join(result.output.split())
    assert "1.400e+04 physics steps (tuning 1.300e+04, validation 1.000e+03" in text
    assert "GAINTUNE_MAX_JOB_STEPS" in text and "physics_substeps" in text
    assert not out.exists()


def test_a_folder_or_a_file_of_the_wrong_kind_is_named_in_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    scenario = ROOT / "studies" / "scenarios" / "paper_nominal_square.yaml"
    for target, said in [
        (ROOT / "studies" / "examples", "a folder; give one study file"),
        (scenario, "this is a scenario file, not a study"),
    ]:
        code = main(["tune", str(target), "--controller", "pid", "--out", str(tmp_path / "x")])
        err = capsys.readouterr().err
        assert code == 2 and said in err and "Traceback" not in err, err


def test_batch_of_a_folder_tunes_its_studies_and_passes_over_its_scenarios(
    tmp_path: Path, study_file: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    folder = study_file.parent
    (folder / "scenario.yaml").write_text("name: extra\nduration_s: 0.5\n")
    out = tmp_path / "results"
    assert (
        main(["batch", str(folder), "--out", str(out), "--iterations", "1", "--particles", "4"])
        == 0
    )
    assert "1 file(s)" in capsys.readouterr().err
    assert json.loads((out / "summary.json").read_text()).keys() == {load_study(study_file).name}


def test_an_arm_scenario_s_row_says_what_its_figures_are() -> None:
    """Its J is the mean over the moving joints, its other figures its `joint`'s."""
    arm = Scenario(name="reach", mode="arm", joint="elbow_joint")
    caption = arm_caption([Scenario(name="nominal"), arm])
    assert caption is not None and "mean over the moving joints" in caption
    assert "reach: elbow_joint" in caption and "nominal" not in caption
    assert arm_caption([Scenario(name="nominal")]) is None


def test_the_joint_table_shows_a_per_joint_run_without_a_j_of_each_joint() -> None:
    """Joint by joint, each joint's J; per joint (one search space) the joints have no J
    of their own (the table raised KeyError on one before)."""
    from rich.console import Console

    from gaintune.tuner.results import JointResult

    def cells(joints: dict[str, JointResult]) -> list[list[str]]:
        console = Console(record=True, width=100)
        console.print(joint_table("pid", "arm", joints))
        lines = [line for line in console.export_text().splitlines() if "_joint" in line]
        return [[cell.strip() for cell in line.split("│")[1:4]] for line in lines]

    by_joint = JointResult(best_gains={"kp": 120.0}, objective=2.5, scenarios={})
    assert cells({"elbow_joint": by_joint}) == [["elbow_joint", "2.5000", "kp=120"]]
    per_joint = JointResult(best_gains={"kp": 120.0})
    assert cells({"elbow_joint": per_joint}) == [["elbow_joint", "-", "kp=120"]]
