"""Robots: upload a URDF, list the uploaded ones, read one back, delete one."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Query, Request, Response, status
from fastapi.concurrency import run_in_threadpool

from gaintune.api.deps import Reader, RobotsDep, SettingsDep, Writer
from gaintune.api.limits import client_of
from gaintune.api.schemas import RobotPublic

router = APIRouter(prefix="/robots", tags=["robots"])
URDF_MEDIA_TYPES = ("application/xml", "text/xml", "application/octet-stream")


@router.post(
    "",
    status_code=status.HTTP_201_CREATED,
    dependencies=[Writer],
    responses={
        200: {"description": "These bytes were uploaded before: the stored robot"},
        413: {"description": "Above GAINTUNE_MAX_URDF_BYTES"},
        429: {"description": "The client has GAINTUNE_MAX_ROBOTS robots: delete one"},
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
    settings: SettingsDep,
    name: Annotated[str | None, Query(min_length=1, max_length=200)] = None,
) -> RobotPublic:
    """Upload a URDF as the request body (`Content-Type: application/xml`). It is parsed
    here, by defusedxml then pinocchio: a DTD, an entity, a joint naming a missing link,
    a negative mass or a non-positive inertia is a 422 that says which. Meshes are not
    needed. The robot's id is the sha256 of the bytes. A client may hold
    `GAINTUNE_MAX_ROBOTS` robots (429 past them)."""
    data = await request.body()
    client = client_of(request)
    robot, created = await run_in_threadpool(robots.add, data, name, client, settings.max_robots)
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
    """The URDF's bytes as uploaded, as a file download: user content, never rendered
    by the browser on the service's origin (it could carry an XHTML script)."""
    robot = robots.get(robot_id)
    return Response(
        robot.urdf,
        media_type="application/xml",
        headers={"Content-Disposition": f'attachment; filename="{robot.id}.urdf"'},
    )


@router.delete(
    "/{robot_id}",
    status_code=status.HTTP_204_NO_CONTENT,
    dependencies=[Writer],
    responses={409: {"description": "A queued or running job uses the robot"}},
)
def delete_robot(robot_id: str, robots: RobotsDep) -> Response:
    """Delete an uploaded robot (a 409 while a queued or running job uses it)."""
    robots.delete(robot_id)
    return Response(status_code=status.HTTP_204_NO_CONTENT)
