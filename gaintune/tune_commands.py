"""`gaintune tune` and `gaintune export` (`gaintune batch` is in `batch_commands`).

A first Ctrl-C stops a run cleanly after the current iteration: the checkpoint is kept,
the best gains so far are written, and `--resume` continues exactly where it stopped.
A second Ctrl-C aborts at once.
"""

from __future__ import annotations

import signal
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import replace
from pathlib import Path
from types import FrameType
from typing import Annotated, Any

import typer

from gaintune.choices import (
    CONTROLLER_NAMES,
    EXPORT_FORMAT_NAMES,
    OPTIMIZER_NAMES,
    ROS2_NODE_NAMES,
    ROS_DISTRO_NAMES,
)
from gaintune.console import console, err_console, metrics_table, tuning_progress, user_errors
from gaintune.options import ItersAlias, either_spelling
from gaintune.sim.errors import InputError
from gaintune.tuner.best_gains import NATIVE, ROS2_CONTROL, BestGains
from gaintune.tuner.results import IterationRecord, JointResult

INTERRUPTED_EXIT = 130
DaskOption = Annotated[
    str | None,
    typer.Option(
        "--dask",
        help="run the closed loops on this Dask scheduler (tcp://host:8786); "
        "results are identical to a local run",
    ),
]
CLUSTER_EXIT = 1  # the Dask cluster could not run an iteration (not the input's fault)


class StopFlag:
    """Set by the first Ctrl-C; polled by the tuning loop after each iteration."""

    def __init__(self) -> None:
        self.requested = False

    def __call__(self) -> bool:
        return self.requested


@contextmanager
def stop_on_interrupt() -> Iterator[StopFlag]:
    flag = StopFlag()
    previous = signal.getsignal(signal.SIGINT)

    def handler(signum: int, frame: FrameType | None) -> None:
        if flag.requested:  # second Ctrl-C: abort now
            signal.signal(signal.SIGINT, previous)
            raise KeyboardInterrupt
        flag.requested = True
        err_console.print("[yellow]stopping after this iteration (Ctrl-C again to abort)[/]")

    signal.signal(signal.SIGINT, handler)
    try:
        yield flag
    finally:
        signal.signal(signal.SIGINT, previous)


def run_with_progress(spec: Any, checkpoint: Any, resume: bool, label: str, stop: StopFlag) -> Any:
    """run_tuning with a progress bar: iteration, best objective, ETA."""
    from gaintune.tuner.tuning import run_tuning

    with tuning_progress(err_console) as progress:
        task = progress.add_task(label, total=spec.total_iterations, best="-")

        def on_iteration(record: IterationRecord) -> None:
            progress.update(task, completed=record.iteration, best=f"{record.best_objective:.4g}")

        def on_phase(what: str) -> None:
            progress.update(task, description=f"{label}: {what}")

        return run_tuning(
            spec,
            checkpoint,
            resume=resume,
            on_iteration=on_iteration,
            should_stop=stop,
            on_phase=on_phase,
        )


def on_executor(spec: Any, dask: str | None) -> Any:
    """The spec on `--dask`'s scheduler if given (over the study's `executor:`), with the
    service's retry settings (GAINTUNE_DASK_RETRIES, _BACKOFF_SECONDS, _TIMEOUT_SECONDS)."""
    if dask is None:
        return spec
    from gaintune.api.settings import Settings
    from gaintune.tuner.executor_config import scheduler_address

    executor = Settings().dask_executor(scheduler_address(dask), spec.executor.chunk_steps)
    return replace(spec, executor=executor)


@contextmanager
def cluster_errors(then: str) -> Iterator[None]:
    """A cluster that cannot run the iterations: one line, exit 1, checkpoint kept."""
    from gaintune.tuner.executor import ExecutorError

    try:
        yield
    except ExecutorError as e:
        message = f"[bold red]error:[/] {e}; the checkpoint is kept: {then}"
        err_console.print(message, soft_wrap=True)
        raise typer.Exit(CLUSTER_EXIT) from None


def default_checkpoint(out: Path) -> Path:
    return out.with_name(out.name + ".checkpoint")


def tune(
    study: Annotated[Path, typer.Argument(help="study YAML file")],
    *,
    controller: Annotated[str, typer.Option(help=CONTROLLER_NAMES)],
    out: Annotated[Path, typer.Option(help="where to write the best-gain YAML")],
    optimizer: Annotated[
        str | None, typer.Option(help=f"{OPTIMIZER_NAMES} (default: the study's)")
    ] = None,
    iterations: Annotated[
        int | None, typer.Option(help="iterations (default: the study's)")
    ] = None,
    particles: Annotated[
        int | None, typer.Option(help="particles / trials per iteration (default: the study's)")
    ] = None,
    seed: Annotated[int | None, typer.Option(help="seed (default: the study's)")] = None,
    checkpoint: Annotated[
        Path | None, typer.Option(help="checkpoint file (default: OUT.checkpoint)")
    ] = None,
    resume: Annotated[bool, typer.Option(help="continue from the checkpoint")] = False,
    dask: DaskOption = None,
    dry_run: Annotated[
        bool,
        typer.Option(
            "--dry-run", help="print the job's cost in physics steps (as the service counts it)"
        ),
    ] = False,
    iters: ItersAlias = None,
) -> None:
    """Tune one controller's gains on a study and write the best-gain YAML."""
    from gaintune.tuner.best_gains import write_best_gains
    from gaintune.tuner.checkpoint import FileCheckpoint
    from gaintune.tuner.study import load_study

    with user_errors():
        iterations = either_spelling(iterations, iters, "--iterations", "--iters")
        st = load_study(study)
        spec = on_executor(
            st.tune_spec(
                controller,
                optimizer=optimizer,
                iterations=iterations,
                particles=particles,
                seed=seed,
            ),
            dask,
        )
        if dry_run:
            print_cost(spec)
            return
        store = FileCheckpoint(checkpoint or default_checkpoint(out))
        if resume and not store.path.exists():
            raise InputError(f"--resume: no checkpoint at {store.path}")
        with stop_on_interrupt() as stop, cluster_errors("rerun with --resume"):
            result = run_with_progress(spec, store, resume, f"{controller} {spec.optimizer}", stop)
        written = write_best_gains(result, out, st.name)
    if result.joint_results is not None:
        console.print(joint_table(controller, st.name, result.joint_results))
    else:
        table = metrics_table(
            f"{controller}: best gains on {st.name}",
            {name: m for name, m in result.scenario_metrics.items()},
            first_column="scenario",
        )
        table.caption = arm_caption(spec.scenarios)
        console.print(table)
    console.print(f"best objective {result.best_objective:.6g}; gains written to {written}")
    if result.stopped_early:
        console.print(
            f"stopped after iteration {result.iterations_done}/{spec.total_iterations}; "
            f"continue with --resume (checkpoint {store.path})"
        )
        raise typer.Exit(INTERRUPTED_EXIT)


def arm_caption(scenarios: Any) -> str | None:
    """What an arm-mode scenario's row holds: J over its moving joints, the other
    figures those of its `joint` (`sim.result.finish`)."""
    arm = [f"{sc.name}: {sc.joint}" for sc in scenarios if sc.mode == "arm"]
    if not arm:
        return None
    return (
        "arm mode: J is the mean over the moving joints, the other figures are the "
        f"scenario's joint's ({', '.join(arm)})"
    )


def print_cost(spec: Any) -> None:
    """The run's physics steps by the service's formula, against its limit."""
    from gaintune.api.settings import Settings
    from gaintune.tuner.budget import FORMULA, job_cost

    cost, limit = job_cost(spec), Settings().max_job_steps
    verdict = "within" if cost.total <= limit else "above"
    console.print(f"cost: {cost.describe()}")
    console.print(f"formula: {FORMULA}")
    console.print(f"{verdict} the service's limit GAINTUNE_MAX_JOB_STEPS = {limit:.3e}")


def joint_table(controller: str, study: str, joints: dict[str, JointResult]) -> Any:
    """Joint by joint: each joint's J and gains, in tuning order (its scenarios' metrics
    are in the best-gain YAML's `joint_by_joint` block). Per joint (one search space),
    each joint's gains under "-": no joint has a run, or a J, of its own."""
    from rich.table import Table

    table = Table(title=f"{controller}: each joint's own gains on {study}, in tuning order")
    for column in ("joint", "J", "gains"):
        table.add_column(column, justify="left" if column != "J" else "right")
    for joint, run in joints.items():
        gains = ", ".join(f"{k}={v:.4g}" for k, v in run.best_gains.items())
        objective = "-" if run.objective is None else f"{run.objective:.4f}"
        table.add_row(joint, objective, gains)
    return table


def export(
    gains: Annotated[Path, typer.Argument(help="a best-gain YAML written by gaintune")],
    format_: Annotated[str, typer.Option("--format", help=EXPORT_FORMAT_NAMES)] = NATIVE,
    out: Annotated[Path | None, typer.Option(help="write here instead of stdout")] = None,
    node: Annotated[
        str, typer.Option(help=f"with --format ros2_control: {ROS2_NODE_NAMES}")
    ] = "joint_trajectory_controller",
    ros_distro: Annotated[
        str, typer.Option(help=f"with --format ros2_control: {ROS_DISTRO_NAMES}")
    ] = "jazzy",
) -> None:
    """Convert a best-gain YAML: ros2_control parameters (ros2_pid gains), or the native
    form. Gains of another law are refused (exit 2), saying what to tune instead."""
    from gaintune.tuner.best_gains import EXPORT_FORMATS, dump_yaml, read_best_gains
    from gaintune.tuner.ros2_control import NotControlToolboxError, ros2_control_document

    with user_errors():
        if format_ not in EXPORT_FORMATS:
            raise InputError(f"--format: {format_!r}; use {EXPORT_FORMAT_NAMES}")
        best = read_best_gains(gains)
        document = best.document
        if format_ == ROS2_CONTROL:
            try:
                document = ros2_control_document(best, node, ros_distro)
            except NotControlToolboxError as e:
                raise InputError(f"{gains}: {e}: {retune_command(best, e.instead)}") from None
    text = dump_yaml(document)
    if out is None:
        print(text, end="")
    else:
        out.write_text(text)
        err_console.print(f"written to {out}")


def retune_command(best: BestGains, controller: str) -> str:
    """The command that tunes `controller` on the study a best-gain file was tuned on."""
    study = (best.document.get("provenance") or {}).get("study")
    on = f" (STUDY.yaml: the study {study!r})" if study else ""
    return f"gaintune tune STUDY.yaml --controller {controller} --out {controller}.yaml{on}"
