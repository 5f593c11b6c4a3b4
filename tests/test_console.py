"""Terminal output: the progress line of a tuning run on a narrow terminal."""

from __future__ import annotations

import re

import pytest
from rich.console import Console

from gaintune.console import metrics_table, tuning_progress


@pytest.mark.parametrize(
    "label",
    [
        "pid pso",
        "paper_nominal_with_disturbance: dosmc: checking the margins of the best gains",
    ],
)
def test_the_progress_line_keeps_best_j_and_eta_on_80_columns(label: str) -> None:
    now = [0.0]  # the console's clock, which rich's ETA reads: 3 s per iteration
    terminal = Console(width=80, record=True, get_time=lambda: now[0])
    with tuning_progress(terminal) as bar:
        task = bar.add_task(label, total=20, best="-")
        for iteration in range(1, 8):
            now[0] += 3.0
            bar.update(task, completed=iteration, best=f"{-1.234e5 + iteration:.4g}")
    (line,) = terminal.export_text().splitlines()  # one line, not wrapped
    assert len(line) <= 80
    assert "7/20 best J -1.234e+05 0:00:21" in line
    assert re.search(r"ETA 0:00:[34]\d$", line), line  # 13 iterations left at 3 s
    assert line.startswith(label[:4])


def test_the_metrics_table_shows_a_trajectory_s_tracking_columns_in_place_of_step_ones() -> None:
    step = {"rise_time_s": 0.1, "overshoot_pct": 2.0, "path_rms_error_deg": None}
    path = {"rise_time_s": None, "path_rms_error_deg": 0.03, "goal_error_deg": 0.001}

    def headers(rows: dict[str, dict[str, object]]) -> list[str]:
        return [str(c.header) for c in metrics_table("t", rows).columns]

    assert headers({"a": step})[1:4] == ["t_r (s)", "M_p (%)", "t_s (s)"]
    assert "rms e_p (deg)" not in headers({"a": step})
    tracking = headers({"b": path})
    assert tracking[1:5] == ["max e_p (deg)", "rms e_p (deg)", "e_goal (deg)", "t_goal (s)"]
    assert "t_r (s)" not in tracking and "e_ss (deg)" in tracking
    both = headers({"a": step, "b": path})
    assert {"t_r (s)", "rms e_p (deg)"} <= set(both)
