"""One robust study's iteration on the local executor and on a 2-process Dask LocalCluster.

    python -m benchmarks.dask_scaling [--json] [--repeats 5] [--controller dosmc]

The iteration: 30 candidates x the 64 scenarios of studies/examples/robust_matrix.yaml
(the disturbance step drawn over inertia, payload, friction, actuator gain and noise,
each checked at one and two periods of extra delay), the study's own objective and
constraint. Measured in the same run:
- dask, first (this process has then run no kernel of its own): the same points on
  `LocalCluster(n_workers=2, threads_per_worker=1)` with worker processes, one numba
  thread each: the first iteration (each worker loads the kernels), then the median of
  `--repeats`; its chunks and the bytes they moved (pickled, both ways);
- the overhead of a chunk: round trips of chunks with the same arguments that simulate
  nothing;
- local: the evaluate step in this process (numba's threads on every core), and on one
  thread (what one Dask worker with `--nthreads 1` gets).
The result of every Dask iteration is checked equal, to the bit, to the local one.
Goal on this 2-core machine (overhead, not speed-up): the Dask iteration at most 20 %
slower than the local one. From the figures, the scaling model of the README: kernel
speed k per worker core, overhead o per chunk, and the expected time per iteration on
N workers.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
# this file's own folder first on the path would make `import distributed` import it


if TYPE_CHECKING:
    from gaintune.tuner.dask_executor import DaskExecutor
    from gaintune.tuner.evaluate import Evaluation, Evaluator
    from gaintune.tuner.executor import Executor

# The project's modules are imported inside the functions: the LocalCluster's worker
# processes import this file again when they start, before their NUMBA_NUM_THREADS=1 is
# set, and numba reads it once, at its import.

STUDY = ROOT / "studies" / "examples" / "robust_matrix.yaml"
CANDIDATES = 30
WORKERS = 2


def evaluator(controller: str, executor: Executor) -> Evaluator:
    from gaintune.sim.controllers import get_controller
    from gaintune.tuner.evaluate import Evaluator
    from gaintune.tuner.space import search_space
    from gaintune.tuner.study import load_study

    spec = load_study(STUDY).tune_spec(controller)
    return Evaluator.of(spec, search_space(get_controller(controller), spec.search_space), executor)


def timed(ev: Evaluator, unit: np.ndarray, repeats: int) -> tuple[float, Evaluation]:
    times, last = [], None
    for _ in range(repeats):
        start = time.perf_counter()
        last = ev.evaluate(unit)
        times.append(time.perf_counter() - start)
    assert last is not None
    return statistics.median(times), last


def same(a: Evaluation, b: Evaluation) -> bool:
    return all(
        np.array_equal(getattr(a, k), getattr(b, k), equal_nan=True)
        for k in ("objective", "per_scenario", "components", "violation")
    )


def _nothing(*args: Any) -> list[Any]:
    return []


def chunk_overhead_ms(executor: DaskExecutor, ev: Evaluator, unit: np.ndarray) -> float:
    """A chunk's round trip with its real arguments and no simulation, per chunk."""
    from gaintune.tuner.executor import Work, plan_chunks

    client = executor.client()
    work = Work(
        controller=ev.space.controller.name,
        scenarios=ev.scenarios,
        gains=ev.space.to_gains(unit),
        weights=ev.weights,
        constraints=ev.constraints,
        survival=ev.survival,
    )
    chunks = plan_chunks(work, executor.chunk_steps)
    rounds = []
    for _ in range(5):
        start = time.perf_counter()
        futures = [
            client.submit(
                _nothing,
                [work.scenarios[i] for i in c.scenarios],
                work.gains[c.start : c.stop],
                pure=False,
            )
            for c in chunks
        ]
        client.gather(futures)
        rounds.append((time.perf_counter() - start) * 1000.0 / len(chunks))
    return statistics.median(rounds)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--controller", default="dosmc")
    args = parser.parse_args()
    from distributed import LocalCluster

    from gaintune.sim.parallel import kernel_threads, set_kernel_threads
    from gaintune.sim.runtime import configure_process
    from gaintune.tuner.dask_executor import DaskExecutor
    from gaintune.tuner.executor import LocalExecutor, control_steps

    configure_process()

    local = evaluator(args.controller, LocalExecutor())
    unit = np.random.default_rng(0).random((CANDIDATES, local.space.dims))
    steps = CANDIDATES * sum(control_steps(sc, local.constraints) for sc in local.scenarios)
    # the cluster first: a client that has just run parallel kernels itself keeps its
    # OpenMP threads spinning for a while, on the cores the local workers need
    with LocalCluster(
        n_workers=WORKERS,
        threads_per_worker=1,
        processes=True,
        dashboard_address=None,
        # two worker processes on two cores: one numba thread each, as the README's
        # `dask worker --nworkers N --nthreads 1` advice says (more oversubscribes)
        env={"NUMBA_NUM_THREADS": "1"},
    ) as cluster:
        executor = DaskExecutor(cluster.scheduler_address)
        remote = evaluator(args.controller, executor)
        start = time.perf_counter()
        first = remote.evaluate(unit)
        first_s = time.perf_counter() - start
        dask_s, last = timed(remote, unit, args.repeats)
        stats = executor.stats
        overhead_ms = chunk_overhead_ms(executor, remote, unit)
        executor.close()
    local.evaluate(unit)  # kernels loaded
    local_s, reference = timed(local, unit, args.repeats)
    threads = kernel_threads()
    set_kernel_threads(1)
    one_thread_s, _ = timed(local, unit, args.repeats)
    set_kernel_threads(threads)
    identical = same(first, reference) and same(last, reference)
    k = steps / one_thread_s  # control steps per second on one core
    row = {
        "study": str(STUDY.relative_to(ROOT)),
        "controller": args.controller,
        "candidates": CANDIDATES,
        "scenarios": len(local.scenarios),
        "control_steps_per_iteration": steps,
        "local_s": local_s,
        "local_one_thread_s": one_thread_s,
        "local_threads": threads,
        "dask_workers": WORKERS,
        "dask_first_iteration_s": first_s,
        "dask_s": dask_s,
        "chunks": stats.chunks,
        "chunk_steps": executor.chunk_steps,
        "bytes_sent": stats.bytes_sent,
        "bytes_received": stats.bytes_received,
        "overhead_per_chunk_ms": overhead_ms,
        "overhead_fraction": (dask_s - local_s) / local_s,
        "speed_up": local_s / dask_s,
        "parallel_efficiency": one_thread_s / (WORKERS * dask_s),
        "kernel_steps_per_s_per_core": k,
        "identical": identical,
    }
    if args.json:
        print(json.dumps(row, indent=2))
    else:
        print(
            f"{args.controller}: {CANDIDATES} candidates x {row['scenarios']} scenarios = "
            f"{steps / 1e6:.1f} M control steps an iteration"
        )
        print(
            f"local:  {local_s:.3f} s ({threads} threads), {one_thread_s:.3f} s on one thread "
            f"({k / 1e6:.1f} M steps/s)"
        )
        print(
            f"dask:   {dask_s:.3f} s on {WORKERS} worker processes (first iteration "
            f"{first_s:.2f} s), {stats.chunks} chunks of <= {executor.chunk_steps / 1e6:g} M "
            f"steps, {stats.bytes_sent / 1e3:.0f} kB out, {stats.bytes_received / 1e3:.0f} kB "
            f"back, {overhead_ms:.1f} ms per chunk"
        )
        print(
            f"overhead {100 * row['overhead_fraction']:+.1f} % of the local time; speed-up "
            f"{row['speed_up']:.2f}x; parallel efficiency {row['parallel_efficiency']:.2f}; "
            f"identical to the local result: {identical}"
        )
    if not identical:
        raise SystemExit("the Dask iteration differs from the local one")


if __name__ == "__main__":
    main()
