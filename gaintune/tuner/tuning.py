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
from dataclasses import KW_ONLY, dataclass, field, replace
from typing import Any

import numpy as np

from gaintune.sim.objective import FAILURE_PENALTY
from gaintune.tuner.best_measures import (
    gains_at,
    margins_of,
    pareto_of,
    pinned_metrics,
    validation_of,
)
from gaintune.tuner.checkpoint import CheckpointError, CheckpointStore, RunState, StageState
from gaintune.tuner.evaluate import Evaluation, Evaluator
from gaintune.tuner.executor import Executor, IterationInterruptedError
from gaintune.tuner.joints import (
    StagedCheckpoint,
    held_run,
    space_of,
    starting_gains,
)
from gaintune.tuner.optimizers import Optimizer, get_optimizer

# IterationRecord is imported here also for the checkpoints written before it moved to
# `tuner.results`: their pickles name it gaintune.tuner.tuning.IterationRecord
from gaintune.tuner.results import IterationRecord, JointResult, TuneResult
from gaintune.tuner.space import SearchSpace
from gaintune.tuner.spec import TuneSpec, moving_joints


class NothingTunedError(RuntimeError):
    """The run was interrupted before its first iteration finished: no best gains."""


ProgressCallback = Callable[[IterationRecord], None]
PhaseCallback = Callable[[str], None]
StopCallback = Callable[[], bool]


@dataclass(frozen=True, kw_only=True)
class _Hooks:
    """What the caller of `run_tuning` hears of the run and answers (`run_tuning` says
    when each is called), handed on as one to each stage of the run."""

    on_iteration: ProgressCallback | None = None
    should_stop: StopCallback | None = None
    on_phase: PhaseCallback | None = None
    interrupt: StopCallback | None = None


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
        tune = _tune_joints if spec.strategy == "joint_by_joint" else _tune
        hooks = _Hooks(
            on_iteration=on_iteration,
            should_stop=should_stop,
            on_phase=on_phase,
            interrupt=interrupt,
        )
        return tune(spec, checkpoint, executor, resume=resume, hooks=hooks)
    finally:
        executor.close()


def _tune_joints(
    spec: TuneSpec,
    checkpoint: CheckpointStore | None,
    executor: Executor,
    *,
    resume: bool,
    hooks: _Hooks,
) -> TuneResult:
    """Each moving joint in turn (`tuner.joints`); iterations are numbered across the
    joints, so the run's progress goes from 1 to `spec.total_iterations`."""
    order = moving_joints(spec.scenarios)
    saved = checkpoint.load() if (checkpoint is not None and resume) else None
    start, held, per_joint, history = _joints_so_far(spec, order, saved)
    result: TuneResult | None = None
    started, sim_seconds = time.perf_counter(), 0.0
    for k in range(start, len(order)):
        joint = order[k]
        offset = k * spec.iterations
        before = list(history)  # the joints before this one
        stage = StageState(
            joint=joint,
            offset=offset,
            held=dict(held),
            per_joint=dict(per_joint),
            history=tuple(before),
        )
        # each joint's swarm its own start
        run = replace(held_run(spec, held, joint), seed=spec.seed + k)
        store = None if checkpoint is None else StagedCheckpoint(checkpoint, stage)
        try:
            result = _tune(
                run,
                store,
                executor,
                resume=resume and k == start,
                hooks=replace(hooks, on_iteration=_renumbered(hooks.on_iteration, offset)),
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
        per_joint[joint] = _joint_summary(result)
        if result.stopped_early:
            break
    assert result is not None
    result.history = history
    result.iterations_done = len(history)
    result.joint_results = per_joint
    result.sim_seconds, result.wall_seconds = sim_seconds, time.perf_counter() - started
    return result


def _joints_so_far(
    spec: TuneSpec, order: list[str], saved: RunState | None
) -> tuple[int, dict[str, dict[str, float]], dict[str, JointResult], list[IterationRecord]]:
    """Where a joint-by-joint run starts: the first joint, every joint's held gains, the
    results and history of the joints before it (from the checkpoint's stage)."""
    held = {name: starting_gains(spec.controller, spec.search_space) for name in order}
    per_joint: dict[str, JointResult] = {}
    history: list[IterationRecord] = []
    start = 0
    stage = None if saved is None else saved.stage
    if stage is not None and stage.joint in order:
        start = order.index(stage.joint)
        held.update(stage.held)
        per_joint, history = dict(stage.per_joint), list(stage.history)
    return start, held, per_joint, history


def _joint_summary(result: TuneResult) -> JointResult:
    """One joint's run as the joint-by-joint result holds it."""
    return JointResult(
        best_gains=dict(result.best_gains),
        objective=result.best_objective,
        scenarios=result.scenario_metrics,
        iterations_done=result.iterations_done,
    )


def _renumbered(on_iteration: ProgressCallback | None, offset: int) -> ProgressCallback:
    """A joint's iteration records as the run numbers them, after the joints before."""

    def renumbered(record: IterationRecord) -> None:
        if on_iteration is not None:
            on_iteration(replace(record, iteration=record.iteration + offset))

    return renumbered


@dataclass
class _Progress:
    """A run between two iterations: what its checkpoint holds, and the simulated time."""

    best_unit: np.ndarray
    best_objective: float
    _: KW_ONLY
    history: list[IterationRecord] = field(default_factory=list)
    done: int = 0
    elapsed_before: float = 0.0  # the runs before a resume
    sim_seconds: float = 0.0

    def add(self, points: np.ndarray, evaluation: Evaluation, started: float) -> IterationRecord:
        """The next iteration, evaluated: the best so far updated, its record kept."""
        self.sim_seconds += evaluation.sim_seconds
        i = int(np.argmin(evaluation.objective))
        if evaluation.objective[i] < self.best_objective:
            self.best_objective, self.best_unit = float(evaluation.objective[i]), points[i].copy()
        record = IterationRecord(
            iteration=self.done + 1,
            best_objective=self.best_objective,
            iteration_best=float(evaluation.objective[i]),
            mean_objective=float(np.mean(evaluation.objective)),
            failed=int(np.sum(evaluation.aggregated >= FAILURE_PENALTY)),
            elapsed_s=self.elapsed_before + time.perf_counter() - started,
        )
        self.history.append(record)
        self.done += 1
        return record

    def state(self, fingerprint: str, optimizer: dict[str, Any], elapsed_s: float) -> RunState:
        """What a checkpoint holds after the iterations done."""
        return RunState(
            fingerprint=fingerprint,
            iteration=self.done,
            optimizer=optimizer,
            history=self.history,
            best_unit=self.best_unit,
            best_objective=self.best_objective,
            elapsed_s=elapsed_s,
        )


def _resumed(
    state: RunState | None, fingerprint: str, optimizer: Optimizer, dims: int
) -> _Progress:
    """A fresh run's progress, or the checkpoint's (the optimiser restored to it)."""
    if state is None:
        return _Progress(np.full(dims, np.nan), np.inf)
    if state.fingerprint != fingerprint:
        raise CheckpointError(
            "checkpoint: it belongs to another run (study, controller, optimizer, particles or "
            "seed differ, or another version of the simulator wrote it)"
        )
    optimizer.restore(state.optimizer)
    return _Progress(
        state.best_unit,
        state.best_objective,
        history=list(state.history),
        done=state.iteration,
        elapsed_before=state.elapsed_s,
    )


def _tune(
    spec: TuneSpec,
    checkpoint: CheckpointStore | None,
    executor: Executor,
    *,
    resume: bool,
    hooks: _Hooks,
) -> TuneResult:
    started = time.perf_counter()
    space = space_of(spec)
    evaluator = Evaluator.of(spec, space, executor)
    engine = get_optimizer(spec.optimizer)
    optimizer = engine(
        space.names, spec.particles, spec.seed, spec.options, constrained=bool(spec.constraints)
    )
    fingerprint = spec.fingerprint()  # hashes every scenario: once per run, not per save
    state = checkpoint.load() if (checkpoint is not None and resume) else None
    progress = _resumed(state, fingerprint, optimizer, space.dims)
    stopped = interrupted = False
    for _ in range(progress.done, spec.iterations):
        points = optimizer.ask()
        try:
            evaluation = evaluator.evaluate(points, hooks.interrupt)
        except IterationInterruptedError:
            stopped = interrupted = True
            break
        optimizer.tell(points, evaluation.objective, evaluation.components, evaluation.violation)
        record = progress.add(points, evaluation, started)
        done = progress.done
        if checkpoint is not None:
            checkpoint.save(progress.state(fingerprint, optimizer.state(), record.elapsed_s))
        if hooks.on_iteration is not None:
            hooks.on_iteration(record)
        if done < spec.iterations and hooks.interrupt is not None and hooks.interrupt():
            stopped = interrupted = True
            break
        if hooks.should_stop is not None and hooks.should_stop() and done < spec.iterations:
            stopped = True
            break
    if progress.done == 0:
        raise NothingTunedError("interrupted before its first iteration finished")
    return _result(
        spec=spec,
        space=space,
        evaluator=evaluator,
        pareto_points=optimizer.pareto(),
        progress=progress,
        stopped=stopped,
        wall_seconds=time.perf_counter() - started,
        on_phase=hooks.on_phase,
        margins=not interrupted,
    )


def _result(
    *,
    spec: TuneSpec,
    space: SearchSpace,
    evaluator: Evaluator,
    pareto_points: list[tuple[np.ndarray, np.ndarray]],
    progress: _Progress,
    stopped: bool,
    wall_seconds: float,
    on_phase: PhaseCallback | None = None,
    margins: bool = True,
) -> TuneResult:
    """The run's result: its best gains simulated again on every scenario, checked
    against the constraints, scored on the held-out scenarios and (`margins`) measured."""
    best_row = space.to_gains(progress.best_unit[None, :])[0]
    results = evaluator.simulate_all(best_row[None, :])
    scenario_metrics = {sc.name: r.sample(0) for sc, r in zip(spec.scenarios, results, strict=True)}
    constraints = evaluator.check(results).of(0) if spec.constraints else None
    validation = validation_of(spec, space, best_row) if spec.validation else None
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
        robustness = margins_of(spec, measured, space, best_row, per_joint)
    pareto = pareto_of(space, spec.weights, pareto_points)
    if held is not None and per_joint is not None:
        spec, scenario_metrics = held, pinned_metrics(held, per_joint, scenario_metrics)
    return TuneResult(
        spec=spec,
        space=space,
        best_gains=gains_at(space, best_row, spec.scenarios[0], per_joint),
        best_objective=progress.best_objective,
        scenario_metrics=scenario_metrics,
        history=progress.history,
        pareto=pareto,
        iterations_done=progress.done,
        stopped_early=stopped,
        sim_seconds=progress.sim_seconds,
        wall_seconds=wall_seconds,
        constraints=constraints,
        validation=validation,
        robustness=robustness,
        robustness_seconds=time.perf_counter() - clock,
        joint_results=(
            None
            if per_joint is None
            else {j: JointResult(best_gains=g) for j, g in per_joint.items()}
        ),
    )
