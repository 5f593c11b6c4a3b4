"""Figures of simulated responses (matplotlib, no display needed)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure

from gaintune.sim.runner import SimResult
from gaintune.sim.scenario import robot_label

if TYPE_CHECKING:
    from gaintune.ident.fit import FitResult
    from gaintune.ident.regression import TorqueFit


def _save(fig: Figure, path: str | Path, dpi: int = 110) -> Path:
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=dpi)
    plt.close(fig)
    return out


def plot_responses(results: Sequence[SimResult], path: str | Path, sample: int = 0) -> Path:
    """Reference and response, tracking error and torque of one sample per result."""
    fig, axes = plt.subplots(3, 1, figsize=(9, 8), sharex=True)
    first = results[0]
    axes[0].plot(first.time_s, np.degrees(first.reference_rad), "k--", lw=1.2, label="reference")
    for result in results:
        label = result.controller.upper()
        row = result.row(sample)
        axes[0].plot(result.time_s, np.degrees(result.position_rad[row]), lw=1.0, label=label)
        error = result.position_rad[row] - result.reference_rad
        axes[1].plot(result.time_s, np.degrees(-error), lw=1.0, label=label)
        if result.torque_nm is not None:
            axes[2].plot(result.time_s, result.torque_nm[row], lw=0.8, label=label)
    axes[0].set_ylabel("joint angle (deg)")
    axes[1].set_ylabel("error (deg)")
    axes[2].set_ylabel("torque command (Nm)")
    axes[2].set_xlabel("time (s)")
    axes[0].set_title(
        f"{first.scenario.name}: {robot_label(first.scenario.robot)} {first.scenario.joint}"
    )
    for ax in axes:
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize=8)
    fig.tight_layout()
    return _save(fig, path, 110)


def plot_convergence(
    histories: dict[str, list[tuple[int, float]]], path: str | Path, title: str = ""
) -> Path:
    """Best objective so far against iteration, one line per controller (log scale)."""
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for name, points in histories.items():
        iterations, best = zip(*points, strict=True)
        ax.plot(iterations, best, marker=".", lw=1.2, label=name.upper())
    ax.set_yscale("log")
    ax.set_xlabel("iteration")
    ax.set_ylabel("best objective J")
    ax.set_title(title or "convergence")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    fig.tight_layout()
    return _save(fig, path, 110)


def plot_sweep(
    values: list[float],
    series: dict[str, list[float | None]],
    path: str | Path,
    xlabel: str,
    title: str,
    *,
    log_x: bool = False,
    bound: float | None = None,
    ylabel: str = "max steady-state error (deg)",
) -> Path:
    """A figure of merit (default: the max steady-state error) against a swept
    parameter, one line per series."""
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for i, (name, errors) in enumerate(series.items()):
        ys = [np.nan if e is None else e for e in errors]
        style = ("-", "--", ":", "-.")[(i // 10) % 4]  # matplotlib's 10 colours repeat
        ax.plot(values, ys, marker="o", lw=1.2, ls=style, label=name.upper())
    if bound is not None:
        ax.axhline(bound, color="k", ls="--", lw=0.8, label="stability bound")
    if log_x:
        ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8 if len(series) > 6 else None)
    fig.tight_layout()
    return _save(fig, path, 110)


def plot_arm(results: Sequence[SimResult], path: str | Path, sample: int = 0) -> Path:
    """Arm mode: reference and response of every moving joint, all controllers overlaid."""
    joints = list((results[0].joints or {}).keys())
    fig, axes = plt.subplots(
        len(joints), 1, figsize=(9, 2.2 * len(joints) + 0.8), sharex=True, squeeze=False
    )
    for ax, name in zip(axes[:, 0], joints, strict=True):
        first = (results[0].joints or {})[name]
        ax.plot(first.time_s, np.degrees(first.reference_rad), "k--", lw=1.0, label="reference")
        for result in results:
            joint = (result.joints or {})[name]
            ax.plot(
                joint.time_s,
                np.degrees(joint.position_rad[joint.row(sample)]),
                lw=1.0,
                label=result.controller.upper(),
            )
        ax.set_ylabel(f"{name}\n(deg)", fontsize=8)
        ax.grid(True, alpha=0.3)
    axes[0, 0].legend(loc="best", fontsize=7)
    axes[0, 0].set_title(
        f"{results[0].scenario.name}: all joints ({robot_label(results[0].scenario.robot)})"
    )
    axes[-1, 0].set_xlabel("time (s)")
    fig.tight_layout()
    return _save(fig, path, 100)


def plot_sensitivity(controller: str, report: dict[str, dict[str, Any]], path: str | Path) -> Path:
    """J against each tuned gain's scale factor (x0.5 .. x2), one panel per scenario:
    a flat line is a gain the controller is insensitive to (the paper's claim 3)."""
    fig, axes = plt.subplots(1, len(report), figsize=(4.5 * len(report), 4), squeeze=False)
    for ax, (scenario, entry) in zip(axes[0], report.items(), strict=True):
        nominal = entry["nominal"]["objective"]
        for gain, factors in entry["sensitivity"].items():
            points = [(1.0, nominal)] + [
                (float(key[1:]), value["objective"])
                for key, value in factors.items()
                if value is not None
            ]
            points.sort()
            ax.plot(*zip(*points, strict=True), marker="o", lw=1.2, label=gain)
        missing = unsimulated(entry)
        if missing:  # say which points are absent rather than draw a line without them
            note = "outside the gain's bounds, not simulated: " + ", ".join(missing)
            ax.text(0.02, 0.02, note, transform=ax.transAxes, fontsize=7, va="bottom")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("gain scale factor")
        ax.set_ylabel("J")
        ax.set_title(f"{controller.upper()} on {scenario}", fontsize=9)
        ax.grid(True, alpha=0.3, which="both")
        ax.legend(fontsize=8)
    fig.tight_layout()
    return _save(fig, path, 110)


def unsimulated(entry: dict[str, Any]) -> list[str]:
    """The sensitivity points a scenario's report leaves out (`tuner.robustness`: a scaled
    gain outside the controller's bounds is not simulated), as "c1 x2"."""
    return [
        f"{gain} {factor}"
        for gain, factors in entry["sensitivity"].items()
        for factor, value in factors.items()
        if value is None
    ]


def save_fit_plot(result: FitResult, path: str | Path) -> Path:
    """An identification: the recorded and the simulated angle, and their difference."""
    log = result.log
    fig, axes = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    axes[0].plot(log.time_s, np.degrees(log.reference_rad), "k--", lw=0.8, label="reference")
    axes[0].plot(log.time_s, np.degrees(log.position_rad), lw=1.4, label="recorded")
    axes[0].plot(log.time_s, np.degrees(result.simulated_rad), lw=0.9, label="simulated")
    axes[1].plot(log.time_s, np.degrees(result.simulated_rad - log.position_rad), lw=0.8)
    axes[0].set_ylabel("joint angle (deg)")
    axes[1].set_ylabel("simulated - recorded (deg)")
    return _fit_figure(
        fig, axes, log.path, r_squared=result.r_squared, fitted=result.fitted, path=path
    )


def save_torque_fit_plot(result: TorqueFit, path: str | Path) -> Path:
    """An identification from a torque log: the recorded and the fitted model's torque
    (where the joint moved), and the angle."""
    log = result.log
    fig, axes = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    axes[0].plot(log.time_s, log.torque_nm, lw=1.4, label="recorded")
    axes[0].plot(log.time_s, result.predicted_nm, lw=0.9, label="fitted model")
    axes[1].plot(log.time_s, np.degrees(log.position_rad), lw=1.0)
    axes[0].set_ylabel("torque at the joint (Nm)")
    axes[1].set_ylabel("joint angle (deg)")
    return _fit_figure(
        fig, axes, log.path, r_squared=result.r_squared, fitted=result.fitted, path=path
    )


def _fit_figure(
    fig: Figure, axes: Any, log: str, *, r_squared: float, fitted: dict[str, Any], path: str | Path
) -> Path:
    """The title (the log, R^2 and the fitted values), grid, legend and file."""
    values = ", ".join(f"{k} {v.value:.4g}" for k, v in fitted.items())
    axes[0].set_title(f"{Path(log).name}: R^2 {r_squared:.5f}; {values}", fontsize=9)
    axes[1].set_xlabel("time (s)")
    for ax in axes:
        ax.grid(True, alpha=0.3)
    axes[0].legend(loc="best", fontsize=8)
    fig.tight_layout()
    return _save(fig, path, 110)
