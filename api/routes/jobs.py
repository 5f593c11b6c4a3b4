"""Jobs: submit, list, get, cancel, result, best-gain YAML, history."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, HTTPException, Query, Response, status

from api.deps import Reader, SettingsDep, StoreDep, Writer
from api.models import JobState
from api.schemas import HistoryPublic, JobCreate, JobPublic, JobsPublic, ResultPublic
from api.specs import build_spec, check_budget
from api.store import JobNotFoundError, JobStateError

router = APIRouter(prefix="/jobs", tags=["jobs"])
MAX_OFFSET = 2**31 - 1


@router.post("", status_code=status.HTTP_201_CREATED, dependencies=[Writer])
def submit_job(job: JobCreate, store: StoreDep, settings: SettingsDep) -> JobPublic:
    """Queue a tuning job; it is validated (and its budget checked) before it is stored."""
    spec = build_spec(job, settings.studies_dir)
    check_budget(spec, settings.max_budget)
    request = job.model_dump(mode="json", exclude_none=True)
    created = store.create(request, spec.controller, spec.optimizer, spec.iterations)
    return JobPublic.of(created)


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


def _get(store: StoreDep, job_id: str) -> JobPublic:
    try:
        return JobPublic.of(store.get(job_id))
    except JobNotFoundError as e:
        raise HTTPException(status.HTTP_404_NOT_FOUND, detail=f"job_id: {e}") from None


@router.get("/{job_id}", dependencies=[Reader])
def get_job(job_id: str, store: StoreDep) -> JobPublic:
    """State, progress (iteration / total), best objective so far, timings, error."""
    return _get(store, job_id)


@router.post("/{job_id}/cancel", dependencies=[Writer])
def cancel_job(job_id: str, store: StoreDep) -> JobPublic:
    """A queued job is cancelled at once; a running one after its current iteration."""
    try:
        return JobPublic.of(store.cancel(job_id))
    except JobNotFoundError as e:
        raise HTTPException(status.HTTP_404_NOT_FOUND, detail=f"job_id: {e}") from None
    except JobStateError as e:
        raise HTTPException(status.HTTP_409_CONFLICT, detail=str(e)) from None


def _finished_job(store: StoreDep, job_id: str) -> tuple[JobPublic, dict[str, object], str]:
    try:
        job = store.get(job_id)
    except JobNotFoundError as e:
        raise HTTPException(status.HTTP_404_NOT_FOUND, detail=f"job_id: {e}") from None
    if job.result is None or job.gains_yaml is None:
        reason = f"job {job_id} is {job.state}" + (f": {job.error}" if job.error else "")
        raise HTTPException(status.HTTP_409_CONFLICT, detail=f"no result yet; {reason}")
    return JobPublic.of(job), job.result, job.gains_yaml


@router.get("/{job_id}/result", dependencies=[Reader])
def get_result(job_id: str, store: StoreDep) -> ResultPublic:
    """Best gains, per-scenario metrics and, for NSGA-II, the Pareto front."""
    job, result, _ = _finished_job(store, job_id)
    return ResultPublic(id=job.id, state=job.state, controller=job.controller, **result)  # type: ignore[arg-type]


@router.get(
    "/{job_id}/gains.yaml",
    dependencies=[Reader],
    response_class=Response,
    responses={200: {"content": {"application/yaml": {}}}},
)
def download_gains(job_id: str, store: StoreDep) -> Response:
    """The best-gain YAML as a file download."""
    job, _, text = _finished_job(store, job_id)
    filename = f"gaintune-{job.controller}-{job.id[:8]}.yaml"
    return Response(
        text,
        media_type="application/yaml",
        headers={"Content-Disposition": f'attachment; filename="{filename}"'},
    )


@router.get("/{job_id}/history", dependencies=[Reader])
def get_history(job_id: str, store: StoreDep) -> HistoryPublic:
    """Best and mean objective per iteration so far."""
    try:
        history = store.get(job_id).history
    except JobNotFoundError as e:
        raise HTTPException(status.HTTP_404_NOT_FOUND, detail=f"job_id: {e}") from None
    return HistoryPublic(data=history, count=len(history))
