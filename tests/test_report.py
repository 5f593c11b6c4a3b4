"""`gaintune report` on the paper's cases with a reduced budget."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import yaml

from gaintune.cli import main
from tests.conftest import ROOT
from tests.test_cli import JSON_KEYS


@pytest.fixture(scope="module")
def report(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, object]]:
    out = tmp_path_factory.mktemp("report")
    assert (
        main(
            [
                "report",
                str(ROOT / "studies" / "paper"),
                "--out",
                str(out),
                "--iterations",
                "3",
                "--particles",
                "6",
            ]
        )
        == 0
    )
    return out, json.loads((out / "report.json").read_text())


@pytest.mark.slow
def test_report_has_every_key_for_every_controller_and_case(
    report: tuple[Path, dict[str, object]],
) -> None:
    out, document = report
    cases: dict[str, dict[str, dict[str, object]]] = document  # type: ignore[assignment]
    for controller in ("pid", "smc", "ladrc", "dosmc"):
        assert JSON_KEYS <= set(cases["nominal"][controller])
        assert isinstance(cases["disturbance"][controller]["max_steady_error_deg"], float)
    for controller in ("ladrc", "dosmc"):
        assert isinstance(cases["mismatch"][controller]["error_spread_deg"], float)
    assert "min_stable_snr_db" in cases["noise"]
    for controller in ("pid", "smc", "ladrc", "dosmc"):
        delay = cases["delay"][controller]
        assert delay["values"] == [0, 1, 2, 3, 5]
        assert len(delay["max_steady_error_deg"]) == len(delay["chattering_nm"]) == 5  # type: ignore[arg-type]
        # no delay is the disturbance case's step itself
        step = cases["disturbance"][controller]["scenarios"]["paper-disturbance-step"]  # type: ignore[index]
        assert delay["max_steady_error_deg"][0] == step["max_steady_error_deg"]  # type: ignore[index]
    assert set(document["gains"]) == {"pid", "smc", "ladrc", "dosmc"}  # type: ignore[arg-type]
    text = (out / "report.md").read_text()
    assert "Table 1" in text and "Fig. 9" in text and "Fig. 10" in text and "Fig. 6" in text
    assert "Actuation delay" in text
    for png in (
        "fig_paper-nominal-square.png",
        "fig_paper-disturbance-step.png",
        "fig_mismatch.png",
        "fig_noise.png",
        "fig_delay.png",
    ):
        assert (out / png).read_bytes()[:4] == b"\x89PNG"
    # the tuned gains are written and load back for --gains-from
    assert (out / "gains" / "dosmc.yaml").exists()


@pytest.mark.slow
def test_report_reuses_gains_from_a_folder(
    report: tuple[Path, dict[str, object]], tmp_path: Path
) -> None:
    out, document = report
    assert (
        main(
            [
                "report",
                str(ROOT / "studies" / "paper"),
                "--out",
                str(tmp_path),
                "--gains-from",
                str(out / "gains"),
            ]
        )
        == 0
    )
    again = json.loads((tmp_path / "report.json").read_text())
    assert again["gains"] == document["gains"]
    assert again["disturbance"] == document["disturbance"]


@pytest.mark.slow
@pytest.mark.xfail(
    strict=True,
    reason=(
        "does not reproduce (README, Results): the disturbance sine is infeasible with the "
        "paper's own friction and d1 through the actuator's DC gain of 0.625, and on the "
        "step the nominal objective makes PID stiff while DOSMC's J has no slope towards "
        "stiffness, so its tuned gains stay moderate"
    ),
)
def test_dosmc_rejects_the_disturbance_better_than_pid(
    report: tuple[Path, dict[str, object]],
) -> None:
    cases: dict[str, dict[str, dict[str, float]]] = report[1]  # type: ignore[assignment]
    disturbance = cases["disturbance"]
    assert disturbance["dosmc"]["max_steady_error_deg"] < disturbance["pid"]["max_steady_error_deg"]


@pytest.mark.slow
def test_robust_paper_report_runs_its_constraints_both_limit_readings_and_margins(
    tmp_path: Path,
) -> None:
    """studies/paper_robust with a reduced budget: every case runs, the disturbance case
    has both readings of the rating, and the robustness case holds every controller's
    margins on both of its scenarios; the link reading makes the sine feasible."""
    out = tmp_path / "robust"
    args = ["report", str(ROOT / "studies" / "paper_robust"), "--out", str(out)]
    assert main([*args, "--iterations", "2", "--particles", "4"]) == 0
    document = json.loads((out / "report.json").read_text())
    for controller in ("pid", "smc", "ladrc", "dosmc"):
        scenarios = document["disturbance"][controller]["scenarios"]
        assert {"paper-disturbance-sine", "paper-disturbance-sine-link-limit"} <= set(scenarios)
        margins = document["robustness"][controller]
        assert set(margins) == {"paper-nominal-square", "paper-disturbance-step"}
        for block in margins.values():
            assert {"delay_margin", "gain_margin", "sensitivity"} <= set(block)
    budgets = document["torque_budget"]
    assert not budgets["paper-disturbance-sine"]["feasible"]
    assert budgets["paper-disturbance-sine-link-limit"]["feasible"]
    gains = yaml.safe_load((out / "gains" / "pid.yaml").read_text())
    assert gains["constraints"]["bounds"] == {
        "delay_margin_steps": {"min": 2.0, "max": None},
        "saturated_fraction": {"min": None, "max": 0.3},
    }
    assert (out / "fig_sensitivity_paper-disturbance-step.png").read_bytes()[:4] == b"\x89PNG"
    assert "Robustness of the gains" in (out / "report.md").read_text()


def test_seeds_are_parsed_and_conflicting_options_refused(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    from gaintune.report_commands import parse_seeds

    assert parse_seeds("1-4") == [1, 2, 3, 4]
    assert parse_seeds("1,3, 5") == [1, 3, 5]
    folder = str(ROOT / "studies" / "paper")
    for bad in (["--seeds", "x"], ["--seeds", "1-2", "--seed", "3"]):
        assert main(["report", folder, "--out", str(tmp_path), *bad]) == 2
        assert "--seeds" in capsys.readouterr().err
