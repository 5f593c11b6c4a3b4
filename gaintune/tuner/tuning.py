"""The tuning loop: ask, simulate the batch across scenarios, tell, checkpoint, repeat.

Every iteration ends with a checkpoint of the optimiser's state, the history and the best
point so far; `run_tuning(..., resume=True)` continues from it and gives exactly the
result of a run that was never interrupted. An `interrupt` callback is asked between the
chunks of each iteration too: a True answer abandons the iteration in progress, which is
neither kept nor checkpointed (a resume runs it again, so the result is still exact).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from gaintune.sim.controllers import get_controller
from gaintune.sim.objective import FAILURE_PENALTY
from gaintune.sim.robot import joint_name
from gaintune.sim.scenario import Scenario
from gaintune.tuner.checkpoint import CheckpointError, CheckpointStore, RunState
from gaintune.tuner.evaluate import Evaluator
from gaintune.tuner.executor import Executor, IterationInterruptedError
from gaintune.tuner.joints import (
    StagedCheckpoint,
    held_run,
    per_joint_joints,
    starting_gains,
)
from gaintune.tuner.optimizers import get_optimizer
from gaintune.tuner.robustness import scenario_robustness
from gaintune.tuner.space import SearchSpace, search_space
from gaintune.tuner.spec import TuneSpec, moving_joints


class NothingTunedError(RuntimeError):
    """The run was interrupted before its first iteration finished: no best gains."""


@dataclass(frozen=True)
class IterationRecord:
    """One finished iteration: the tuner's record, a job's history entry in the API."""

    iteration: int  # 1-based
    best_objective: float  # best so far
    iteration_best: float
    mean_objective: float
    failed: int  # candidates of this iteration that diverged or failed
    elapsed_s: float


@dataclass
class TuneResult:
    spec: TuneSpec
    space: SearchSpace
    best_gains: dict[str, float]
    best_objective: float
    scenario_metrics: dict[str, dict[str, Any]]
    history: list[IterationRecord]
    pareto: list[dict[str, Any]]
    iterations_done: int
    stopped_early: bool
    sim_seconds: float
    wall_seconds: float
    # the best gains against the constraints ({satisfied, violation, misses}), on the
    # held-out scenarios ({objective, scenarios}), and their margins per scenario
    constraints: dict[str, Any] | None = None
    validation: dict[str, Any] | None = None
    robustness: dict[str, Any] | None = None
    robustness_seconds: float = 0.0  # measuring the margins of the best gains
    # joint by joint: per joint, in tuning order, its best gains, J and metrics
    joint_results: dict[str, Any] | None = None


ProgressCallback = Callable[[IterationRecord], None]
PhaseCallback = Callable[[str], None]
StopCallback = Callable[[], bool]


def run_tuning(
    spec: TuneSpec,
    checkpoint: CheckpointStore | None = None,
    *,
    resume: bool = False,
    on_iteration: ProgressCallback | None = None,
    should_stop: StopCallback | None = None,
    on_phase: PhaseCallback | None = None,
    interrupt: StopCallback | None = None,
) -> TuneResult:
    """Tune `spec.controller` and return the best gains with their metrics.

    `on_phase` hears of the work after the last iteration that takes time (measuring the
    best gains' margins: seconds per scenario, half a minute for an arm scenario).

    `should_stop` is polled after each iteration (and its checkpoint): a True answer ends
    the run cleanly with the best so far, `stopped_early=True`. The closed loops run
    where `spec.executor` says (a Dask cluster's connection is closed at the end).

    `interrupt` is asked between the chunks of every iteration and after it: a True
    answer abandons the iteration in progress (not checkpointed) and ends the run with
    the best of the iterations before, `stopped_early=True`, without measuring its
    margins (`robustness` None: they take seconds to minutes); NothingTunedError if no
    iteration had finished, in this call or in the checkpoint it resumed.
    """
    executor = spec.executor.build()
    try:
        if spec.strategy == "joint_by_joint":
            return _tune_joints(
                spec, checkpoint, executor, resume, on_iteration, should_stop, on_phase, interrupt
            )
        return _tune(
            spec, checkpoint, executor, resume, on_iteration, should_stop, on_phase, interrupt
        )
    finally:
        executor.close()


def space_of(spec: TuneSpec) -> SearchSpace:
    """The run's search space: one gain set, or per joint (`strategy: per_joint`)."""
    joints: tuple[str, ...] = ()
    if spec.strategy == "per_joint":
        joints = per_joint_joints(spec.scenarios)
    return search_space(get_controller(spec.controller), spec.search_space, joints)


def _tune_joints(
    spec: TuneSpec,
    checkpoint: CheckpointStore | None,
    executor: Executor,
    resume: bool,
    on_iteration: ProgressCallback | None,
    should_stop: StopCallback | None,
    on_phase: PhaseCallback | None,
    interrupt: StopCallback | None,
) -> TuneResult:
    """Each moving joint in turn (`tuner.joints`); iterations are numbered across the
    joints, so the run's progress goes from 1 to `spec.total_iterations`."""
    order = moving_joints(spec.scenarios)
    held = {name: starting_gains(spec.controller, spec.search_space) for name in order}
    per_joint: dict[str, Any] = {}
    history: list[IterationRecord] = []
    start = 0
    saved = checkpoint.load() if (checkpoint is not None and resume) else None
    if saved is not None and saved.stage is not None and saved.stage.get("joint") in order:
        start = order.index(saved.stage["joint"])
        held.update(saved.stage["held"])
        per_joint, history = dict(saved.stage["per_joint"]), list(saved.stage["history"])
    result: TuneResult | None = None
    started, sim_seconds = time.perf_counter(), 0.0
    for k in range(start, len(order)):
        joint = order[k]
        offset = k * spec.iterations
        before = list(history)  # the joints before this one
        stage = {
            "joint": joint,
            "offset": offset,
            "held": dict(held),
            "per_joint": dict(per_joint),
            "history": before,
        }

        def renumbered(record: IterationRecord, offset: int = offset) -> None:
            if on_iteration is not None:
                on_iteration(replace(record, iteration=record.iteration + offset))

        # each joint's swarm its own start
        run = replace(held_run(spec, held, joint), seed=spec.seed + k)
        store = None if checkpoint is None else StagedCheckpoint(checkpoint, stage)
        try:
            result = _tune(
                run,
                store,
                executor,
                resume and k == start,
                renumbered,
                should_stop,
                on_phase,
                interrupt,
            )
        except NothingTunedError:
            if result is None:
                raise
            result.stopped_early = True  # in this joint's first iteration: the joints before
            break
        # the joint's records (a resumed joint's from its checkpoint too), numbered on
        history = before + [replace(h, iteration=h.iteration + offset) for h in result.history]
        sim_seconds += result.sim_seconds
        held[joint] = dict(result.best_gains)
        per_joint[joint] = {
            "best_gains": dict(result.best_gains),
            "objective": result.best_objective,
            "scenarios": result.scenario_metrics,
            "iterations_done": result.iterations_done,
        }
        if result.stopped_early:
            break
    assert result is not None
    result.history = history
    result.iterations_done = len(history)
    result.joint_results = per_joint
    result.sim_seconds, result.wall_seconds = sim_seconds, time.perf_counter() - started
    return result


def _tune(
    spec: TuneSpec,
    checkpoint: CheckpointStore | None,
    executor: Executor,
    resume: bool,
    on_iteration: ProgressCallback | None,
    should_stop: StopCallback | None,
    on_phase: PhaseCallback | None,
    interrupt: StopCallback | None,
) -> TuneResult:
    started = time.perf_counter()
    space = space_of(spec)
    evaluator = Evaluator.of(spec, space, executor)
    engine = get_optimizer(spec.optimizer)
    optimizer = engine(
        space.names, spec.particles, spec.seed, spec.options, constrained=bool(spec.constraints)
    )
    history: list[IterationRecord] = []
    best_unit = np.full(space.dims, np.nan)
    best_objective = np.inf
    done, sim_seconds, elapsed_before = 0, 0.0, 0.0
    fingerprint = spec.fingerprint()  # hashes every scenario: once per run, not per save
    state = checkpoint.load() if (checkpoint is not None and resume) else None
    if state is not None:
        if state.fingerprint != fingerprint:
            raise CheckpointError(
                "checkpoint: it belongs to another run (study, controller, "
                "optimizer, particles or seed differ, or another version of the simulator "
                "wrote it)"
            )
        optimizer.restore(state.optimizer)
        history = list(state.history)
        best_unit, best_objective = state.best_unit, state.best_objective
        done, elapsed_before = state.iteration, state.elapsed_s
    stopped = interrupted = False
    for iteration in range(done, spec.iterations):
        points = optimizer.ask()
        try:
            evaluation = evaluator.evaluate(points, interrupt)
        except IterationInterruptedError:
            stopped = interrupted = True
            break
        optimizer.tell(points, evaluation.objective, evaluation.components, evaluation.violation)
        sim_seconds += evaluation.sim_seconds
        i = int(np.argmin(evaluation.objective))
        if evaluation.objective[i] < best_objective:
            best_objective, best_unit = float(evaluation.objective[i]), points[i].copy()
        record = IterationRecord(
            iteration + 1,
            best_objective,
            float(evaluation.objective[i]),
            float(np.mean(evaluation.objective)),
            int(np.sum(evaluation.aggregated >= FAILURE_PENALTY)),
            elapsed_before + time.perf_counter() - started,
        )
        history.append(record)
        done = iteration + 1
        if checkpoint is not None:
            checkpoint.save(
                RunState(
                    fingerprint,
                    done,
                    optimizer.state(),
                    history,
                    best_unit,
                    best_objective,
                    record.elapsed_s,
                )
            )
        if on_iteration is not None:
            on_iteration(record)
        if done < spec.iterations and interrupt is not None and interrupt():
            stopped = interrupted = True
            break
        if should_stop is not None and should_stop() and done < spec.iterations:
            stopped = True
            break
    if done == 0:
        raise NothingTunedError("interrupted before its first iteration finished")
    return _result(
        spec,
        space,
        evaluator,
        optimizer.pareto(),
        best_unit,
        best_objective,
        history,
        done,
        stopped,
        sim_seconds,
        time.perf_counter() - started,
        on_phase,
        margins=not interrupted,
    )


def _result(
    spec: TuneSpec,
    space: SearchSpace,
    evaluator: Evaluator,
    pareto_points: list[tuple[np.ndarray, np.ndarray]],
    best_unit: np.ndarray,
    best_objective: float,
    history: list[IterationRecord],
    done: int,
    stopped: bool,
    sim_seconds: float,
    wall_seconds: float,
    on_phase: PhaseCallback | None = None,
    margins: bool = True,
) -> TuneResult:
    best_row = space.to_gains(best_unit[None, :])[0]
    results = evaluator.simulate_all(best_row[None, :])
    scenario_metrics = {sc.name: r.sample(0) for sc, r in zip(spec.scenarios, results, strict=True)}
    constraints = evaluator.check(results).of(0) if spec.constraints else None
    validation = None
    if spec.validation:
        held_out = Evaluator(
            space, spec.validation, spec.weights, spec.aggregate, spec.cvar_fraction
        )
        scored = held_out.simulate_all(best_row[None, :])
        per_scenario = np.column_stack([r.objective for r in scored])
        validation = {
            "objective": float(held_out.aggregated(per_scenario)[0]),
            "scenarios": {r.scenario.name: r.sample(0) for r in scored},
        }
    # a per-joint result is held as its file holds it: each scenario's joint simulated,
    # the other joints pinned at their gains (`tuner.joints.held_run`)
    per_joint = space.joint_gains_dict(best_row) if space.joints else None
    held = None if per_joint is None else held_run(spec, per_joint)
    robustness = None
    clock = time.perf_counter()
    if spec.robustness and margins:
        source = held or spec
        measured = source.robustness_scenarios or source.scenarios
        if on_phase is not None:
            on_phase(f"measuring the best gains' margins on {len(measured)} scenario(s)")
        tuned = list(dict.fromkeys(d.gain.name for d in space.dimensions))
        robustness = {
            sc.name: scenario_robustness(
                sc,
                spec.controller,
                gains_at(space, best_row, sc, per_joint),
                spec.survival,
                weights=spec.weights,
                tuned=tuned,
            ).to_dict()
            for sc in measured
        }
    w = spec.weights
    pareto = []
    for unit, values in pareto_points:
        pareto.append(
            {
                "gains": gains_of(space, space.to_gains(unit[None, :])[0]),
                "rise_time_s": float(values[0] * w.rise_time_scale_s),
                "overshoot_pct": float(values[1] * w.overshoot_scale_pct),
                "steady_state_error_deg": float(values[2] * w.steady_state_error_scale_deg),
            }
        )
    if held is not None and per_joint is not None:
        spec, scenario_metrics = held, _pinned_metrics(held, per_joint, scenario_metrics)
    focus_gains = gains_at(space, best_row, spec.scenarios[0], per_joint)
    return TuneResult(
        spec,
        space,
        focus_gains,
        best_objective,
        scenario_metrics,
        history,
        pareto,
        done,
        stopped,
        sim_seconds,
        wall_seconds,
        constraints,
        validation,
        robustness,
        time.perf_counter() - clock,
        None if per_joint is None else {j: {"best_gains": g} for j, g in per_joint.items()},
    )


def _pinned_metrics(
    held: TuneSpec, per_joint: dict[str, dict[str, float]], metrics: dict[str, dict[str, Any]]
) -> dict[str, dict[str, Any]]:
    """A per-joint run's metrics as its best-gain file reproduces them: each scenario of
    the held run (its joint simulated, the others at their gains) with the joint's gains;
    the objective there is that joint's J (the run's is the mean over joints)."""
    from gaintune.sim.runner import simulate

    rerun = {
        sc.name: simulate(
            sc, held.controller, per_joint[joint_name(sc.robot, sc.joint)], weights=held.weights
        ).sample(0)
        for sc in held.scenarios
    }
    assert set(rerun) == set(metrics)
    return rerun


def gains_at(
    space: SearchSpace,
    row: np.ndarray,
    scenario: Scenario,
    per_joint: dict[str, dict[str, float]] | None,
) -> dict[str, float]:
    """The gains by name that drive a scenario's joint: the one gain set, or in a
    per-joint space that joint's own."""
    if per_joint is None:
        return space.gains_dict(row)
    return per_joint[joint_name(scenario.robot, scenario.joint)]


def gains_of(space: SearchSpace, row: np.ndarray) -> dict[str, Any]:
    """A gain set by name, per joint in a per-joint space."""
    return space.joint_gains_dict(row) if space.joints else space.gains_dict(row)
