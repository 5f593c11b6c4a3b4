"""Terminal output shared by the commands: consoles, the metrics table, user errors."""

from __future__ import annotations

import logging
import math
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

import typer
from rich.console import Console
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    ProgressColumn,
    Task,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
)
from rich.progress_bar import ProgressBar
from rich.table import Table
from rich.text import Text

from gaintune.sim.compiling import KERNEL_LOGGER
from gaintune.sim.errors import InputError

err_console = Console(stderr=True)
console = Console()
console.width = max(console.width, 120)  # the metrics table needs about 115 columns

USER_ERROR_EXIT = 2

TABLE_COLUMNS = (
    ("rise_time_s", "t_r (s)", "{:.4f}"),
    ("overshoot_pct", "M_p (%)", "{:.3f}"),
    ("settling_time_s", "t_s (s)", "{:.4f}"),
    ("steady_state_error_deg", "e_ss (deg)", "{:.5f}"),
    ("max_steady_error_deg", "max e (deg)", "{:.5f}"),
    ("rms_error_deg", "rms e (deg)", "{:.4f}"),
    ("chattering_nm", "TV(tau) (Nm)", "{:.1f}"),
    ("objective", "J", "{:.3f}"),
)
STEP_COLUMNS = 3  # the first TABLE_COLUMNS: rise, overshoot, settling (step edges only)
# a trajectory's (`sim.tracking`), shown where a row has them
TRACKING_COLUMNS = (
    ("path_max_error_deg", "max e_p (deg)", "{:.4f}"),
    ("path_rms_error_deg", "rms e_p (deg)", "{:.4f}"),
    ("goal_error_deg", "e_goal (deg)", "{:.5f}"),
    ("goal_settling_time_s", "t_goal (s)", "{:.4f}"),
)


def table_columns(rows: dict[str, dict[str, Any]]) -> tuple[tuple[str, str, str], ...]:
    """The step columns where a row has step metrics, a trajectory's tracking columns
    where a row has those (both for a mix), then the error and torque columns."""

    def some(key: str) -> bool:
        return any(_fmt(m.get(key), "{}") != "-" for m in rows.values())

    step = TABLE_COLUMNS[:STEP_COLUMNS]
    tracking = TRACKING_COLUMNS if some("path_rms_error_deg") else ()
    if tracking and not some("rise_time_s"):
        step = ()
    return (*step, *tracking, *TABLE_COLUMNS[STEP_COLUMNS:])


@contextmanager
def user_errors() -> Iterator[None]:
    """Turn the library's validation errors into one message and exit code 2."""
    try:
        yield
    except InputError as e:
        # soft_wrap: one line however long, as the error contract promises
        err_console.print(f"[bold red]error:[/] {e}", markup=True, highlight=False, soft_wrap=True)
        raise typer.Exit(USER_ERROR_EXIT) from None


def _fmt(value: Any, pattern: str) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "-"
    if isinstance(value, bool):
        return "yes" if value else "no"
    return pattern.format(value)


class CompileNotes(logging.Handler):
    """The simulator's word before a compile and after it (`sim.compiling`), dimmed on
    stderr, so that a first run never sits silent."""

    def emit(self, record: logging.LogRecord) -> None:
        err_console.print(f"[dim]{record.getMessage()}[/]", highlight=False, soft_wrap=True)


def show_kernel_compiles() -> None:
    """Print kernel compiles on stderr (the interactive commands; the server and its
    workers log them instead, `api.observability.configure_logging`)."""
    logger = logging.getLogger(KERNEL_LOGGER)
    if not any(isinstance(h, CompileNotes) for h in logger.handlers):
        logger.addHandler(CompileNotes())
    logger.setLevel(logging.INFO)
    logger.propagate = False


def metrics_table(
    title: str, rows: dict[str, dict[str, Any]], first_column: str = "controller"
) -> Table:
    """One row per controller (or scenario) with the paper's Table 1 columns and more."""
    table = Table(title=title)
    table.add_column(first_column)
    columns = table_columns(rows)
    for _, header, _ in columns:
        table.add_column(header, justify="right")
    table.add_column("ok")
    for name, metrics in rows.items():
        table.add_row(
            name,
            *(_fmt(metrics.get(k), p) for k, _, p in columns),
            _fmt(metrics.get("success"), ""),
        )
    return table


# what the figures after the bar take at most: "9999/9999", "best J -1.234e+05",
# "10:00:00", "ETA", "10:00:00" and the spaces between the columns
FIGURES_WIDTH = 9 + 17 + 8 + 3 + 8 + 6
BAR_WIDTH = (10, 40)  # the bar's narrowest and widest


def bar_width(line_width: int) -> int:
    """The bar takes a third of what the figures leave, within BAR_WIDTH."""
    narrowest, widest = BAR_WIDTH
    return max(narrowest, min(widest, (line_width - FIGURES_WIDTH) // 3))


class FittedLabel(ProgressColumn):
    """The task's label, cut with an ellipsis to the room the line leaves it: a long
    label ("paper_nominal: dosmc: checking margins") never pushes the figures (best J,
    ETA) off an 80-column terminal, as a rich table column would."""

    def __init__(self, target: Console) -> None:
        super().__init__()
        self.target = target

    def render(self, task: Task) -> Text:
        width = self.target.width
        room = max(4, width - FIGURES_WIDTH - bar_width(width) - 1)
        label = Text(task.description, style="bold", no_wrap=True)
        label.truncate(room, overflow="ellipsis")
        return label


class FittedBar(BarColumn):
    """A bar as wide as `bar_width` says for the terminal's width now."""

    def __init__(self, target: Console) -> None:
        super().__init__()
        self.target = target

    def render(self, task: Task) -> ProgressBar:
        self.bar_width = bar_width(self.target.width)
        return super().render(task)


def tuning_progress(target: Console) -> Progress:
    """The bar of a tuning run, local or remote: iterations, best objective, ETA."""
    return Progress(
        FittedLabel(target),
        FittedBar(target),
        MofNCompleteColumn(),
        TextColumn("best J {task.fields[best]}"),
        TimeElapsedColumn(),
        TextColumn("ETA"),
        TimeRemainingColumn(),
        console=target,
        transient=False,
    )


def margins_table(title: str, report: dict[str, dict[str, Any]], first: str = "scenario") -> Table:
    from gaintune.report.tables import MARGIN_HEADERS, margin_cells

    table = Table(title=title)
    table.add_column(first)
    for header in MARGIN_HEADERS:
        table.add_column(header, justify="right")
    for name, entry in report.items():
        table.add_row(name, *margin_cells(entry))
    return table
