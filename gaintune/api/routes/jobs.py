"""Jobs: submit, list, get, cancel, delete, result, best-gain YAML and its ros2_control
form, history, the responses of the best gains."""

from __future__ import annotations

from typing import Annotated, Literal

from fastapi import APIRouter, Header, HTTPException, Query, Request, Response, status

from gaintune.api.deps import JobIdDep, Reader, RobotsDep, SettingsDep, StoreDep, Writer
from gaintune.api.limits import client_of
from gaintune.api.models import JobState
from gaintune.api.robots import is_robot_id
from gaintune.api.schemas import (
    HistoryPublic,
    JobCreate,
    JobPublic,
    JobResult,
    JobsPublic,
    ResponsesPublic,
    ResultPublic,
)
from gaintune.api.specs import build_spec, check_budget
from gaintune.api.step_responses import DEFAULT_MAX_POINTS, job_responses
from gaintune.tuner.best_gains import ExportError, dump_yaml, parse_best_gains
from gaintune.tuner.results import IterationRecord
from gaintune.tuner.ros2_control import NotControlToolboxError, ros2_control_document

router = APIRouter(prefix="/jobs", tags=["jobs"])
MAX_OFFSET = 2**31 - 1


IdempotencyKey = Annotated[
    str | None,
    Header(
        alias="Idempotency-Key",
        min_length=1,
        max_length=200,
        pattern=r"^[\x21-\x7e]+$",
        description="Retries with the same key and body return the same job",
    ),
]


@router.post(
    "",
    status_code=status.HTTP_201_CREATED,
    dependencies=[Writer],
    responses={200: {"description": "A retry: the job this Idempotency-Key created"}},
)
def submit_job(
    job: JobCreate,
    *,
    store: StoreDep,
    settings: SettingsDep,
    robots: RobotsDep,
    request: Request,
    response: Response,
    idempotency_key: IdempotencyKey = None,
) -> JobPublic:
    """Queue a tuning job; it is validated (and its budget checked) before it is stored.

    With an `Idempotency-Key` header, a retry of the same request (a client that timed
    out after the server had stored it) returns the job the first one created, with 200
    and `Idempotent-Replayed: true`; the same key with another body is a 409. A client
    with `GAINTUNE_MAX_QUEUED_JOBS` queued or running jobs gets a 429."""
    spec = build_spec(job, settings.studies_dir, robots)
    check_budget(spec, settings.max_job_steps)
    body = job.model_dump(mode="json", exclude_none=True)
    if idempotency_key is not None and (stored := store.replay(idempotency_key, body)):
        response.status_code = status.HTTP_200_OK  # a retry: never refused by the quota
        response.headers["Idempotent-Replayed"] = "true"
        return JobPublic.of(stored)
    stored, created = store.create(
        body,
        spec.controller,
        spec.optimizer,
        spec.total_iterations,
        idempotency_key=idempotency_key,
        client=client_of(request),
        particles=spec.particles,
        quota=settings.max_queued_jobs,
        robot_id=job.robot if job.robot is not None and is_robot_id(job.robot) else None,
    )
    if not created:  # a retry that raced its first submission
        response.status_code = status.HTTP_200_OK
        response.headers["Idempotent-Replayed"] = "true"
    return JobPublic.of(stored)


@router.get("", dependencies=[Reader])
def list_jobs(
    store: StoreDep,
    state: JobState | None = None,
    # bounded: an integer beyond 64 bits would otherwise reach the database (a 500)
    offset: Annotated[int, Query(ge=0, le=MAX_OFFSET)] = 0,
    limit: Annotated[int, Query(ge=1, le=500)] = 50,
) -> JobsPublic:
    jobs, count = store.list(state, offset, limit)
    return JobsPublic(data=[JobPublic.of(j) for j in jobs], count=count)


@router.get("/{job_id}", dependencies=[Reader])
def get_job(job_id: JobIdDep, store: StoreDep) -> JobPublic:
    """State, progress (iteration / total), best objective so far, timings, error."""
    return JobPublic.of(store.get(job_id))


@router.post("/{job_id}/cancel", dependencies=[Writer])
def cancel_job(job_id: JobIdDep, store: StoreDep) -> JobPublic:
    """A queued job is cancelled at once; a running one after its current iteration."""
    return JobPublic.of(store.cancel(job_id))


@router.delete("/{job_id}", status_code=status.HTTP_204_NO_CONTENT, dependencies=[Writer])
def delete_job(job_id: JobIdDep, store: StoreDep, request: Request) -> Response:
    """Delete a finished job with its result and history (a 409 while it is queued or
    running: cancel it first)."""
    store.delete(job_id)
    request.app.state.responses.forget(job_id)
    return Response(status_code=status.HTTP_204_NO_CONTENT)


def _finished_job(store: StoreDep, job_id: str) -> tuple[JobPublic, dict[str, object], str]:
    job = store.get(job_id)
    if job.result is None or job.gains_yaml is None:
        reason = f"job {job_id} is {job.state}" + (f": {job.error}" if job.error else "")
        raise HTTPException(status.HTTP_409_CONFLICT, detail=f"no result yet; {reason}")
    return JobPublic.of(job), job.result, job.gains_yaml


@router.get("/{job_id}/result", dependencies=[Reader])
def get_result(job_id: JobIdDep, store: StoreDep) -> ResultPublic:
    """Best gains, per-scenario metrics and, for NSGA-II, the Pareto front."""
    job, result, _ = _finished_job(store, job_id)
    stored = JobResult.model_validate(result)
    return ResultPublic(id=job.id, state=job.state, controller=job.controller, **dict(stored))


@router.get(
    "/{job_id}/gains.yaml",
    dependencies=[Reader],
    response_class=Response,
    responses={200: {"content": {"application/yaml": {}}}},
)
def download_gains(job_id: JobIdDep, store: StoreDep) -> Response:
    """The best-gain YAML as a file download."""
    job, _, text = _finished_job(store, job_id)
    filename = f"gaintune-{job.controller}-{job.id[:8]}.yaml"
    return Response(
        text,
        media_type="application/yaml",
        headers={"Content-Disposition": f'attachment; filename="{filename}"'},
    )


@router.get("/{job_id}/history", dependencies=[Reader])
def get_history(job_id: JobIdDep, store: StoreDep) -> HistoryPublic:
    """Best and mean objective per iteration so far."""
    history = [IterationRecord(**entry) for entry in store.get(job_id).history]
    return HistoryPublic(data=history, count=len(history))


@router.get(
    "/{job_id}/ros2_control.yaml",
    dependencies=[Reader],
    response_class=Response,
    responses={
        200: {"content": {"application/yaml": {}}},
        409: {"description": "not a ros2_pid job, a distro that cannot run it, or no result yet"},
    },
)
def download_ros2_control(
    job_id: JobIdDep,
    store: StoreDep,
    node: Literal["joint_trajectory_controller", "pid_controller"] = "joint_trajectory_controller",
    distro: Literal["jazzy", "kilted", "humble"] = "jazzy",
) -> Response:
    """The best gains as ros2_control parameters (`gaintune export --format ros2_control`):
    `ros2_pid` jobs only, under control_toolbox's names; 409 for other controllers, whose
    law control_toolbox's PID does not run, and for a distro that cannot take them."""
    job, _, text = _finished_job(store, job_id)
    best = parse_best_gains(text, f"job {job_id}: gains.yaml")
    try:
        document = ros2_control_document(best, node, distro)
    except NotControlToolboxError as e:
        raise HTTPException(
            status.HTTP_409_CONFLICT,
            detail=f"controller: {e}: submit the job again with controller {e.instead}",
        ) from None
    except ExportError as e:  # ros2_pid for humble: the distro's PID cannot run it
        raise HTTPException(status.HTTP_409_CONFLICT, detail=str(e)) from None
    filename = f"gaintune-{job.controller}-{job.id[:8]}-{node}-{distro}.yaml"
    return Response(
        dump_yaml(document),
        media_type="application/yaml",
        headers={"Content-Disposition": f'attachment; filename="{filename}"'},
    )


@router.get("/{job_id}/responses", dependencies=[Reader])
def get_responses(
    job_id: JobIdDep,
    store: StoreDep,
    request: Request,
    max_points: Annotated[int, Query(ge=2, le=100_000)] = DEFAULT_MAX_POINTS,
) -> ResponsesPublic:
    """The best gains re-simulated on every scenario they were scored on (then on the
    held-out ones): reference, joint angle and torque command against time, thinned to
    `max_points` samples; cached per job. Their metrics equal the job's result."""
    cache = request.app.state.responses
    if (cached := cache.get((job_id, max_points))) is not None:
        return cached
    job, result, text = _finished_job(store, job_id)
    answer = job_responses(job.id, text, JobResult.model_validate(result).best_gains, max_points)
    cache.put((job_id, max_points), answer)
    return answer
