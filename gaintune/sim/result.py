"""A batch of closed-loop runs as a result: `SimResult`, and `finish`, which turns the
lanes a kernel left (`sim.blocks.LaneRun`) into one, in joint or arm mode: the metrics of
each moving joint, the failures, the objective (`sim.objective`), the recordings asked for.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from gaintune.sim.blocks import LaneRun
from gaintune.sim.controllers import ControllerSpec
from gaintune.sim.metrics import holds_of, summarise_holds
from gaintune.sim.objective import ObjectiveWeights, scenario_objective
from gaintune.sim.plant import PlantInputs
from gaintune.sim.scenario import Scenario
from gaintune.sim.signals import Reference
from gaintune.sim.tracking import no_path_metrics, path_metrics


@dataclass(kw_only=True)
class SimResult:
    """B closed-loop runs of one scenario. Per-sample arrays have the batch axis first.

    `error_rad` and `torque_nm` are (R, N) for the R samples in `recorded` (None when
    nothing was recorded); row i is sample `recorded[i]`.
    """

    controller: str
    scenario: Scenario
    gains: np.ndarray
    time_s: np.ndarray
    reference_rad: np.ndarray
    error_rad: np.ndarray | None
    torque_nm: np.ndarray | None
    metrics: dict[str, np.ndarray]
    success: np.ndarray
    fail_time_s: np.ndarray
    objective: np.ndarray
    has_steps: bool = True  # the reference has step edges (step metrics are defined)
    message: list[str] = field(default_factory=list)
    joints: dict[str, SimResult] | None = None  # arm mode: every moving joint
    recorded: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))

    @property
    def position_rad(self) -> np.ndarray:
        """(R, N) joint angle of the recorded samples."""
        if self.error_rad is None:
            raise ValueError("no trajectory was recorded: simulate(..., record=True)")
        return self.reference_rad[None, :] - self.error_rad

    def row(self, sample: int) -> int:
        """The row of `error_rad`, `torque_nm` and `position_rad` that holds a sample."""
        rows = np.flatnonzero(self.recorded == sample)
        if rows.size == 0:
            raise ValueError(f"sample {sample} was not recorded: simulate(..., record=[{sample}])")
        return int(rows[0])

    def sample(self, i: int = 0) -> dict[str, Any]:
        """Metrics of sample i under the stable JSON key names (NaN becomes None)."""
        out: dict[str, Any] = {}
        for key, values in self.metrics.items():
            value = float(values[i])
            out[key] = value if np.isfinite(value) else None
        out["objective"] = float(self.objective[i])
        out["success"] = bool(self.success[i])
        return out

    def to_json(self, i: int = 0) -> str:
        return json.dumps(self.sample(i), indent=2)


def _kept(run: LaneRun, asked: np.ndarray) -> LaneRun:
    """The run with the recordings of the `asked` samples only (all were recorded, in
    sample order, for the tracking metrics)."""
    if np.array_equal(run.recorded, asked):
        return run

    def rows(recording: np.ndarray | None) -> np.ndarray | None:
        return None if recording is None or not asked.size else recording[:, asked]

    return replace(
        run, recorded=asked, error_rad=rows(run.error_rad), torque_nm=rows(run.torque_nm)
    )


def _recordings(run: LaneRun, j: int) -> tuple[np.ndarray | None, np.ndarray | None]:
    """Joint j's recorded error and torque of the recorded samples, NaN after a sample's
    failure step (nothing after a failure is a measurement), or (None, None)."""
    if run.error_rad is None or run.torque_nm is None:
        return None, None
    error, torque = run.error_rad[j].copy(), run.torque_nm[j].copy()
    for row, sample in enumerate(run.recorded):
        if run.fail_step[sample] >= 0:
            error[row, run.fail_step[sample] + 1 :] = np.nan
            torque[row, run.fail_step[sample] + 1 :] = np.nan
    return error, torque


def finish(
    scenario: Scenario,
    spec: ControllerSpec,
    matrix: np.ndarray,
    *,
    inputs: PlantInputs,
    run: LaneRun,
    weights: ObjectiveWeights,
    asked: np.ndarray | None = None,
) -> SimResult:
    """The result of a run in either mode: metrics, failures, objective, recordings.

    In arm mode the result is the scenario's `joint`, with every moving joint in
    `joints`, and its objective is the mean J over the joints whose gains are simulated.
    The recordings kept are those of the `asked` samples (default: all recorded).
    """
    success = run.fail_step < 0
    fail_time = np.where(success, scenario.duration_s, run.fail_step * scenario.step_s)
    outcome = SimResult(
        controller=spec.name,
        scenario=scenario,
        gains=matrix,
        time_s=inputs.time_s,
        reference_rad=inputs.references[inputs.focus].position,
        error_rad=None,
        torque_nm=None,
        metrics={},
        success=success,
        fail_time_s=fail_time,
        objective=np.zeros(success.size),
        message=[
            "ok" if ok else f"diverged at t = {ft:.3f} s"
            for ok, ft in zip(success, fail_time, strict=True)
        ],
    )
    kept = run if asked is None else _kept(run, asked)
    per_joint = {
        name: _joint_result(outcome, inputs, run, kept, j=j, weights=weights)
        for j, name in enumerate(inputs.joints)
    }
    focus = per_joint[inputs.joints[inputs.focus]]
    if scenario.mode == "joint":
        return focus
    tuned = [name for name in inputs.joints if name not in scenario.fixed_gains]
    overall = np.mean([per_joint[name].objective for name in tuned or inputs.joints], axis=0)
    return replace(focus, objective=overall, joints=per_joint)


def _joint_result(
    outcome: SimResult,
    inputs: PlantInputs,
    run: LaneRun,
    kept: LaneRun,
    *,
    j: int,
    weights: ObjectiveWeights,
) -> SimResult:
    """Moving joint j's metrics, objective and recordings, on the run's `outcome`
    (success, failure times and messages, shared by every joint)."""
    n = inputs.time_s.size
    success, fail_time = outcome.success, outcome.fail_time_s
    reference = inputs.references[j]
    holds = len(holds_of(reference.edges, n))
    figures = np.ascontiguousarray(run.holds[j][:, :holds])
    metrics = summarise_holds(figures, np.sqrt(run.sum_sq[j] / n))
    metrics["chattering_nm"] = run.variation_nm[j]
    metrics["saturated_fraction"] = run.saturated_steps[j] / n
    metrics.update(_path_metrics(run, j, inputs.time_s, reference, success.size))
    for key in metrics:
        metrics[key] = np.where(success, metrics[key], np.nan)
    duration_s = outcome.scenario.duration_s
    objective = scenario_objective(
        metrics,
        success,
        fail_time_s=fail_time,
        duration_s=duration_s,
        has_steps=bool(reference.edges),
        weights=weights,
    )
    error, torque = _recordings(kept, j)
    return replace(
        outcome,
        reference_rad=reference.position,
        error_rad=error,
        torque_nm=torque,
        metrics=metrics,
        objective=objective,
        has_steps=bool(reference.edges),
        recorded=kept.recorded,
    )


def _path_metrics(
    run: LaneRun, j: int, time_s: np.ndarray, reference: Reference, batch: int
) -> dict[str, np.ndarray]:
    """Joint j's tracking metrics (`sim.tracking`) from every sample's recorded error;
    NaN for a reference without a goal (the recording then need not hold every sample)."""
    if reference.goal is None or run.error_rad is None:
        return no_path_metrics(batch)
    return path_metrics(time_s, run.error_rad[j], reference.goal)
