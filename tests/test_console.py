"""Terminal output: the progress line of a tuning run on a narrow terminal."""

from __future__ import annotations

import re

import pytest
from rich.console import Console

from gaintune.console import tuning_progress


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
