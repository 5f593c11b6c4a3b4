"""`gaintune submit | jobs | wait | download`: the command line against a remote service.

STUDY is a study on the server (`examples/quick`, as `GET /scenarios` lists them) or a
local study file, whose scenarios, optimiser, objective, seed and search space are sent
inline. The server's URL comes from --server or `GAINTUNE_SERVER`, the token from
`GAINTUNE_API_TOKEN`. Errors print one line and exit with code 2.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Annotated, Any

import typer
from rich.table import Table

from gaintune.api.ids import ID_LENGTH, MIN_ID_PREFIX
from gaintune.choices import CONTROLLER_NAMES, OPTIMIZER_NAMES
from gaintune.client import Client, ServiceError
from gaintune.console import console, tuning_progress, user_errors
from gaintune.sim.errors import InputError

# a typo'd URL should not hang: 4 retries from 0.25 s, about 4 s in all
CLI_RETRIES, CLI_BACKOFF_S = 4, 0.25

JobIdArgument = Annotated[
    str,
    typer.Argument(
        help=f"the job's id, or its first characters (at least {MIN_ID_PREFIX}) if no other "
        "job's id starts with them"
    ),
]
ServerOption = Annotated[
    str | None, typer.Option("--server", help="service URL (default: $GAINTUNE_SERVER)")
]


def _server(server: str | None) -> str:
    url = server or os.environ.get("GAINTUNE_SERVER")
    if not url:
        raise InputError("--server: give the service URL (or set GAINTUNE_SERVER)")
    return url


@contextmanager
def remote(server: str | None) -> Iterator[Client]:
    """The service's client; a refusal or an unreachable service (and any other user
    error inside) prints one line and exits with code 2."""
    with user_errors():
        try:
            with Client(_server(server), retries=CLI_RETRIES, backoff_s=CLI_BACKOFF_S) as client:
                yield client
        except ServiceError as e:
            raise InputError(str(e)) from None


def study_request(study: str) -> dict[str, Any]:
    """The part of a job request that says what to tune on."""
    path = Path(study)
    if not path.is_file():
        return {"study": study.removesuffix(".yaml")}
    from gaintune.tuner.study import load_study

    local = load_study(path)
    spec = local.spec
    request: dict[str, Any] = {
        "scenarios": inline_entries(spec.scenarios, spec, path),
        "optimizer": spec.optimizer.name,
        "iterations": spec.optimizer.iterations,
        "particles": spec.optimizer.particles,
        "seed": spec.seed,
        "weights": spec.objective.weights.model_dump(),
        "aggregate": spec.objective.aggregate,
        "cvar_fraction": spec.objective.cvar_fraction,
        "survival": spec.survival.model_dump(),
        "robustness": spec.robustness,
    }
    if spec.validation:
        request["validation"] = inline_entries(spec.validation, spec, path)
    if spec.constraints:
        request["constraints"] = {
            name: bound.model_dump(exclude_none=True) for name, bound in spec.constraints.items()
        }
    if spec.optimizer.options:
        request["options"] = spec.optimizer.options
    return request


def inline_entries(entries: list[Any], spec: Any, path: Path) -> list[dict[str, Any]]:
    """A study's scenario entries as inline mappings (files read, `set` applied, the
    study's robot and joint written in), each with its `vary:` still unexpanded, so
    the server expands the matrix exactly as a local run does."""
    from gaintune.tuner.study import entry_data

    out = []
    for i, entry in enumerate(entries):
        data, vary, _ = entry_data(entry, f"{path}: {i}", path.parent)
        for key in ("robot", "joint"):
            if getattr(spec, key) is not None:
                data[key] = getattr(spec, key)
        if vary is not None:
            # the draws are part of the study: they keep the study's seed whatever seed
            # the job's optimiser runs with
            seed = spec.seed if vary.seed is None else vary.seed
            data["vary"] = {**vary.model_dump(exclude_none=True), "seed": seed}
        out.append(data)
    return out


def _show_progress(client: Client, job_id: str) -> dict[str, Any]:
    with tuning_progress(console) as bar:
        task = bar.add_task(job_id[:8], total=None, best="-")

        def update(job: dict[str, Any]) -> None:
            best = job.get("best_objective")
            bar.update(
                task,
                total=job["progress"]["total"],
                completed=job["progress"]["iteration"],
                description=f"{job_id[:8]} {job['state']}",
                best=f"{best:.4g}" if best is not None else "-",
            )

        return client.wait(job_id, on_progress=update)


def _finish(client: Client, job: dict[str, Any], out: Path | None) -> None:
    if job["state"] != "succeeded":
        reason = f": {job['error']}" if job.get("error") else ""
        raise InputError(f"job {job['id']} ended {job['state']}{reason}")
    if out is not None:
        out.write_text(client.download(job["id"]))
        console.print(f"best gains written to {out}")


def submit(
    study: Annotated[str, typer.Argument(help="study on the server, or a local study file")],
    *,
    controller: Annotated[str, typer.Option(help=CONTROLLER_NAMES)],
    server: ServerOption = None,
    optimizer: Annotated[str | None, typer.Option(help=OPTIMIZER_NAMES)] = None,
    iterations: Annotated[int | None, typer.Option(help="iterations")] = None,
    particles: Annotated[int | None, typer.Option(help="particles (population)")] = None,
    seed: Annotated[int | None, typer.Option(help="random seed")] = None,
    wait: Annotated[bool, typer.Option("--wait", help="follow the job until it ends")] = False,
    out: Annotated[Path | None, typer.Option(help="with --wait: write the best gains")] = None,
) -> None:
    """Submit a tuning job to a remote `gaintune serve`."""
    with remote(server) as client:
        request = {"controller": controller, **study_request(study)}
        overrides = {"optimizer": optimizer, "iterations": iterations, "particles": particles}
        request.update({k: v for k, v in {**overrides, "seed": seed}.items() if v is not None})
        job = client.submit(request)
        console.print(f"job {job['id']} {job['state']}")
        if wait:
            _finish(client, _show_progress(client, job["id"]), out)


def jobs(
    server: ServerOption = None,
    state: Annotated[str | None, typer.Option(help="only jobs in this state")] = None,
    limit: Annotated[int, typer.Option(help="at most this many")] = 50,
) -> None:
    """List the jobs of a remote service, newest first."""
    with remote(server) as client:
        listing = client.jobs(state, limit=limit)
    console.print(jobs_table(listing))


def jobs_table(listing: dict[str, Any]) -> Table:
    """One row per job, its id whole: `wait`, `download` and every /jobs URL take it, or
    a prefix of it that no other job's id starts with."""
    table = Table(title=f"{listing['count']} job(s)")
    # the id is what users copy: never cut; the other columns wrap or shrink instead
    table.add_column("id", no_wrap=True, min_width=ID_LENGTH)
    for column in ("state", "controller", "optimizer", "progress", "best J", "created"):
        table.add_column(column)
    for job in listing["data"]:
        best = job.get("best_objective")
        table.add_row(
            job["id"],
            job["state"],
            job["controller"],
            job.get("optimizer") or "-",
            f"{job['progress']['iteration']}/{job['progress']['total']}",
            f"{best:.4g}" if best is not None else "-",
            str(job.get("created_at", "-")),
        )
    return table


def wait(
    job_id: JobIdArgument,
    server: ServerOption = None,
    out: Annotated[Path | None, typer.Option(help="write the best gains when it succeeds")] = None,
) -> None:
    """Follow a remote job with a progress bar until it ends (through server restarts)."""
    with remote(server) as client:
        _finish(client, _show_progress(client, job_id), out)


def download(
    job_id: JobIdArgument,
    server: ServerOption = None,
    out: Annotated[Path | None, typer.Option(help="file to write (default: stdout)")] = None,
) -> None:
    """Download the best-gain YAML of a finished remote job."""
    with remote(server) as client:
        text = client.download(job_id)
    if out is None:
        print(text, end="")
    else:
        out.write_text(text)
        console.print(f"best gains written to {out}")
