"""Where an iteration's closed loops run: in this process (`local`) or on a Dask cluster.

The evaluate step hands its candidates x scenarios to an executor as chunks (a run of
scenarios for a slice of the candidates). A chunk is scored by `score_chunk`, the same
compiled kernels as ever, and comes back as a few numbers per candidate and scenario
(`ScenarioScore`: J, success, the three normalised objectives' metrics, the constraint
misses), never a trajectory. Every closed loop of a batch is computed lane by lane,
independently of the others (`sim/lanes.py`), so a chunk's numbers are the rows of the
whole batch's to the bit (tested): neither the executor nor the chunking nor the number
of workers changes a result.

`local` scores one chunk per scenario with every candidate, in this process: exactly
what the evaluate step always did. `dask` sends chunks of about `chunk_steps` control
steps (candidates x steps, the margin checks included) to a Dask scheduler
(`tuner.dask_executor`); Dask recomputes the chunks of a worker that dies, and a
scheduler that goes away makes the iteration retry with backoff and then fail with
`ExecutorError`, so that the tuning loop's checkpoint resumes it later (the service's
queue does). `tuner.executor_config` builds either from a study's `executor:` block.

Given an `interrupt` callback, an executor asks it between pieces of an iteration (the
local one between chunks of `interruptible_chunk_steps`, the Dask one while it waits
for its chunks) and abandons the iteration with `IterationInterruptedError` when it answers
True: a cancel or a deadline stops the work within a chunk, whatever the iteration's
size. Chunking changes no number, so an uninterrupted run is the same to the bit.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from gaintune.sim.controllers import ControllerSpec
from gaintune.sim.grouped import simulate_each
from gaintune.sim.lanes import LANES  # a kernel chunk: candidate slices are multiples of it
from gaintune.sim.objective import ObjectiveWeights
from gaintune.sim.parallel import kernel_threads
from gaintune.sim.scenario import Scenario
from gaintune.tuner.constraints import Constraint, constraint_misses, margin_points
from gaintune.tuner.survival import Survival

log = logging.getLogger("gaintune.executor")

# the metrics NSGA-II's objectives and the failure count need, per candidate
SCORED_METRICS = ("rise_time_s", "overshoot_pct", "steady_state_error_deg")

DEFAULT_CHUNK_STEPS = 2_000_000
# the local executor's chunks when it can be interrupted, per kernel thread: about 50 ms
# of a core's work in joint mode (18 M steps/s), a few kernel calls' overhead an iteration
INTERRUPT_CHUNK_STEPS = 1_000_000
INTERRUPT_POLL_S = 0.2  # the Dask executor asks at least this often while chunks are out
Interrupt = Callable[[], bool]  # True: abandon the iteration


class ExecutorError(RuntimeError):
    """The cluster could not run an iteration (scheduler unreachable after retries)."""


class IterationInterruptedError(Exception):
    """The `interrupt` callback answered True between two chunks: the iteration was
    abandoned, none of its scores exist."""


@dataclass(frozen=True)
class ScenarioScore:
    """One scenario's run of a slice of candidates: per candidate, (n,) arrays."""

    objective: np.ndarray
    success: np.ndarray
    metrics: dict[str, np.ndarray]  # SCORED_METRICS
    misses: dict[str, np.ndarray]  # per constraint, in the evaluator's order
    has_steps: bool  # the scenario's reference has step edges (step metrics exist)

    @staticmethod
    def concat(parts: Sequence[ScenarioScore]) -> ScenarioScore:
        """The slices of one scenario, in candidate order, as one score."""
        if len(parts) == 1:
            return parts[0]
        return ScenarioScore(
            np.concatenate([p.objective for p in parts]),
            np.concatenate([p.success for p in parts]),
            {k: np.concatenate([p.metrics[k] for p in parts]) for k in parts[0].metrics},
            {k: np.concatenate([p.misses[k] for p in parts]) for k in parts[0].misses},
            parts[0].has_steps,
        )


@dataclass(frozen=True, kw_only=True)
class Work:
    """What an iteration scores: every candidate on every scenario."""

    controller: ControllerSpec | str
    scenarios: tuple[Scenario, ...]
    gains: np.ndarray  # (n, n_gains)
    weights: ObjectiveWeights
    constraints: tuple[Constraint, ...]
    survival: Survival


@dataclass(frozen=True)
class Chunk:
    scenarios: tuple[int, ...]  # indices into Work.scenarios
    start: int  # candidate rows [start, stop)
    stop: int


def score_chunk(
    controller: ControllerSpec | str,
    scenarios: Sequence[Scenario],
    gains: np.ndarray,
    *,
    weights: ObjectiveWeights,
    constraints: Sequence[Constraint],
    survival: Survival,
) -> list[ScenarioScore]:
    """Score candidates on scenarios: what a chunk runs, on a Dask worker or here. The
    scenarios that differ only in their plants run in one kernel call (`simulate_each`),
    and so do the margins' check points of all of them (`constraint_misses`)."""
    results = simulate_each(scenarios, controller, gains, weights=weights)
    misses = constraint_misses(constraints, results, survival)
    return [
        ScenarioScore(
            result.objective,
            result.success,
            {key: result.metrics[key] for key in SCORED_METRICS},
            missed,
            result.has_steps,
        )
        for result, missed in zip(results, misses, strict=True)
    ]


def control_steps(scenario: Scenario, constraints: Sequence[Constraint]) -> int:
    """One candidate's control steps on a scenario, with its margin checks' runs."""
    runs = 1 + sum(len(margin_points(c, scenario)) for c in constraints if c.is_margin)
    return runs * math.ceil(scenario.duration_s / scenario.step_s)


def interruptible_chunk_steps(work: Work) -> int:
    """The local executor's chunk size when it may be interrupted: INTERRUPT_CHUNK_STEPS
    physics steps a kernel thread (control steps x the most physics substeps), and never
    fewer than LANES candidates a thread of the longest scenario (the kernel's threads
    take whole lane chunks: narrower slices would leave threads idle, `sim.parallel`)."""
    longest = max(control_steps(scenario, work.constraints) for scenario in work.scenarios)
    substeps = max(scenario.physics_substeps for scenario in work.scenarios)
    per_thread = max(INTERRUPT_CHUNK_STEPS // substeps, LANES * longest)
    return kernel_threads() * per_thread


def plan_chunks(work: Work, chunk_steps: int) -> list[Chunk]:
    """Chunks of about `chunk_steps` control steps: consecutive scenarios grouped for
    all candidates while they fit, a scenario too large split into slices of whole
    lane chunks. Together they cover every (scenario, candidate) once."""
    n = work.gains.shape[0]
    chunks: list[Chunk] = []
    group: list[int] = []
    group_steps = 0
    for i, scenario in enumerate(work.scenarios):
        steps = n * control_steps(scenario, work.constraints)
        if steps > chunk_steps:
            if group:
                chunks.append(Chunk(tuple(group), 0, n))
                group, group_steps = [], 0
            slices = math.ceil(steps / chunk_steps)
            width = LANES * math.ceil(n / slices / LANES)
            chunks += [Chunk((i,), a, min(a + width, n)) for a in range(0, n, width)]
            continue
        if group and group_steps + steps > chunk_steps:
            chunks.append(Chunk(tuple(group), 0, n))
            group, group_steps = [], 0
        group.append(i)
        group_steps += steps
    if group:
        chunks.append(Chunk(tuple(group), 0, n))
    return chunks


def assemble(
    work: Work, chunks: Sequence[Chunk], outcomes: Sequence[list[ScenarioScore]]
) -> list[ScenarioScore]:
    """Per scenario, its slices joined in candidate order."""
    parts: list[list[tuple[int, ScenarioScore]]] = [[] for _ in work.scenarios]
    for chunk, scores in zip(chunks, outcomes, strict=True):
        for index, score in zip(chunk.scenarios, scores, strict=True):
            parts[index].append((chunk.start, score))
    return [ScenarioScore.concat([s for _, s in sorted(p, key=lambda x: x[0])]) for p in parts]


class Executor(Protocol):
    def score(self, work: Work, interrupt: Interrupt | None = None) -> list[ScenarioScore]:
        """Every candidate's scores on every scenario; raises IterationInterruptedError when
        `interrupt` answers True before the last chunk has run."""
        ...

    def close(self) -> None: ...


@dataclass
class LocalExecutor:
    """In this process; by default one chunk per scenario with every candidate (the
    largest batches, what the evaluate step always ran). `chunk_steps` splits it as the
    Dask executor would, for the tests that show chunking changes nothing; an
    `interrupt` callback is asked before each chunk, of `interruptible_chunk_steps`
    unless `chunk_steps` says otherwise."""

    chunk_steps: int | None = None

    def score(self, work: Work, interrupt: Interrupt | None = None) -> list[ScenarioScore]:
        chunk_steps = self.chunk_steps
        if interrupt is not None and chunk_steps is None:
            chunk_steps = interruptible_chunk_steps(work)
        if chunk_steps is None:
            return score_chunk(
                work.controller,
                work.scenarios,
                work.gains,
                weights=work.weights,
                constraints=work.constraints,
                survival=work.survival,
            )
        chunks = plan_chunks(work, chunk_steps)
        outcomes: list[list[ScenarioScore]] = []
        for c in chunks:
            if interrupt is not None and interrupt():
                raise IterationInterruptedError(f"after {len(outcomes)} of {len(chunks)} chunks")
            outcomes.append(
                score_chunk(
                    work.controller,
                    [work.scenarios[i] for i in c.scenarios],
                    work.gains[c.start : c.stop],
                    weights=work.weights,
                    constraints=work.constraints,
                    survival=work.survival,
                )
            )
        return assemble(work, chunks, outcomes)

    def close(self) -> None:
        pass
