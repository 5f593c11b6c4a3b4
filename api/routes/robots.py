"""Robots: upload a URDF, list the uploaded ones, read one back."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Query, Request, Response, status
from fastapi.concurrency import run_in_threadpool

from api.deps import Reader, RobotsDep, Writer
from api.schemas import RobotPublic

router = APIRouter(prefix="/robots", tags=["robots"])
URDF_MEDIA_TYPES = ("application/xml", "text/xml", "application/octet-stream")


@router.post(
    "",
    status_code=status.HTTP_201_CREATED,
    dependencies=[Writer],
    responses={
        200: {"description": "These bytes were uploaded before: the stored robot"},
        413: {"description": "Above GAINTUNE_MAX_URDF_BYTES"},
        422: {"description": "Not a URDF; `detail` names the link, joint or XML problem"},
    },
    openapi_extra={
        "requestBody": {
            "required": True,
            "content": {t: {"schema": {"type": "string"}} for t in URDF_MEDIA_TYPES},
        }
    },
)
async def upload_robot(
    request: Request,
    response: Response,
    robots: RobotsDep,
    name: Annotated[str | None, Query(min_length=1, max_length=200)] = None,
) -> RobotPublic:
    """Upload a URDF as the request body (`Content-Type: application/xml`). It is parsed
    here, by defusedxml then pinocchio: a DTD, an entity, a joint naming a missing link,
    a negative mass or a non-positive inertia is a 422 that says which. Meshes are not
    needed. The robot's id is the sha256 of the bytes."""
    data = await request.body()
    robot, created = await run_in_threadpool(robots.add, data, name)
    if not created:
        response.status_code = status.HTTP_200_OK
    response.headers["Location"] = f"/robots/{robot.id}"
    return RobotPublic.of(robot)


@router.get("", dependencies=[Reader])
def list_robots(robots: RobotsDep) -> list[RobotPublic]:
    """Every uploaded robot, newest first."""
    return [RobotPublic.of(r) for r in robots.list()]


@router.get("/{robot_id}", dependencies=[Reader])
def get_robot(robot_id: str, robots: RobotsDep) -> RobotPublic:
    return RobotPublic.of(robots.get(robot_id))


@router.get(
    "/{robot_id}/urdf",
    dependencies=[Reader],
    response_class=Response,
    responses={200: {"content": {"application/xml": {}}}},
)
def get_robot_urdf(robot_id: str, robots: RobotsDep) -> Response:
    """The URDF's bytes as uploaded."""
    return Response(robots.get(robot_id).urdf, media_type="application/xml")
