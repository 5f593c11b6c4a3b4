"""`gaintune robustness` as a user runs it, and the robustness block a best-gain YAML
carries: the command re-measures exactly what tuning wrote."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import yaml

from gaintune.cli import main
from tests.tuner.test_tuning import STUDY


@pytest.fixture(scope="module")
def best_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("robust")
    study = folder / "study.yaml"
    # a fixed gain and a survival of its own: the command must measure with both again
    study.write_text(
        yaml.safe_dump(
            {
                **STUDY,
                "optimizer": {"particles": 4, "iterations": 2},
                "search_space": {"pid": {"ki": {"fixed": 300.0}}},
                "survival": {"variation_factor": 4.0},
            }
        )
    )
    out = folder / "pid.yaml"
    assert main(["tune", str(study), "--controller", "pid", "--out", str(out)]) == 0
    return out


def test_best_gain_yaml_carries_the_margins_that_the_command_measures(
    best_file: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    document = yaml.safe_load(best_file.read_text())
    written = document["robustness"]["scenarios"]
    assert set(written) == {"step", "disturbed"}
    assert document["robustness"]["survival"]["variation_factor"] == 4.0
    assert document["tuned"] == ["kp", "kd"]
    capsys.readouterr()
    assert main(["robustness", str(best_file), "--json"]) == 0
    measured = json.loads(capsys.readouterr().out)
    assert measured["controller"] == "pid"
    assert measured["scenarios"] == written
    block = written["step"]
    assert block["delay_margin"]["ms"] == block["delay_margin"]["steps"] * 1.0
    assert set(block["sensitivity"]) == set(document["tuned"])


def test_table_and_plot(
    best_file: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    plot = tmp_path / "sensitivity.png"
    assert main(["robustness", str(best_file), "--plot", str(plot)]) == 0
    out = capsys.readouterr().out
    assert "delay margin" in out and "gain high" in out and "disturbed" in out
    assert plot.read_bytes()[:4] == b"\x89PNG"


@pytest.mark.parametrize(
    ("setup", "message"),
    [
        ({"gains": {"kp": 100.0}}, "--controller: the gains file does not name its controller"),
        ({"controller": "pid", "gains": {"kp": 100.0}}, "--scenario: give a scenario file"),
        ({"controller": "pid", "gains": {"kq": 1.0}}, "unknown gain"),
    ],
)
def test_bad_input_exits_2_with_one_line(
    setup: dict[str, object], message: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    gains = tmp_path / "gains.yaml"
    gains.write_text(yaml.safe_dump(setup))
    scenario = tmp_path / "scenario.yaml"
    scenario.write_text(yaml.safe_dump({"duration_s": 0.5}))
    args = ["robustness", str(gains)]
    if "kq" in str(setup):
        args += ["--scenario", str(scenario)]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err


def test_the_sensitivity_figure_names_the_points_it_could_not_simulate(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A tuned gain near its upper bound has no x2 point (it would leave the bounds): the
    figure says so instead of drawing the line without it."""
    from matplotlib.figure import Figure

    from gaintune import plots

    entry = {
        "nominal": {"objective": 2.0},
        "sensitivity": {
            "c1": {"x0.5": {"objective": 3.0}, "x2": None},
            "k": {"x0.5": {"objective": 2.5}, "x2": {"objective": 2.2}},
        },
    }
    assert plots.unsimulated(entry) == ["c1 x2"]
    drawn: list[Figure] = []
    save = plots._save
    monkeypatch.setattr(
        plots, "_save", lambda fig, path, dpi=110: drawn.append(fig) or save(fig, path, dpi)
    )
    plots.plot_sensitivity("dosmc", {"step": entry}, tmp_path / "s.png")
    texts = [text.get_text() for ax in drawn[0].axes for text in ax.texts]
    assert texts == ["outside the gain's bounds, not simulated: c1 x2"]
