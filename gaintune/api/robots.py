"""Uploaded robots: URDFs stored in the database by the sha256 of their bytes.

A job names one by its id; the process that runs the job (the API checking the request,
a worker tuning it) materialises the bytes once as `<robots_dir>/<sha256>.urdf` and the
scenarios point at that file with the sha256 pinned, so a checkpoint's fingerprint names
the content and a file changed underneath is refused (`sim.robot.read_urdf`).
"""

from __future__ import annotations

import os
import re
import tempfile
from collections.abc import Sequence
from pathlib import Path

from sqlalchemy import delete, func, select
from sqlalchemy.exc import IntegrityError

from gaintune.api.db import Database, StorageError
from gaintune.api.models import Job, JobState, Robot, utcnow
from gaintune.sim.errors import InputError
from gaintune.sim.urdf import UrdfError, check_urdf

ROBOT_ID = re.compile(r"^[0-9a-f]{64}$")
# a manipulator has tens of links; the checks after these may look at every pair
MAX_URDF_LINKS = 1000
MAX_URDF_JOINTS = 2000  # a <transmission> names its joint again


class RobotNotFoundError(LookupError):
    """No uploaded robot with that id (HTTP 404)."""


class RobotQuotaError(RuntimeError):
    """The client has its quota of uploaded robots (HTTP 429)."""


class RobotInUseError(RuntimeError):
    """A queued or running job uses the robot (HTTP 409)."""


def check_urdf_size(data: bytes, source: str = "urdf") -> None:
    """Refuse a URDF with more than MAX_URDF_LINKS links or MAX_URDF_JOINTS joints before
    it is parsed: the tags are counted in one linear scan of the bytes (an upper bound:
    a joint named again inside a <transmission> counts too), so the checks that follow,
    which may compare every link with every other, stay within a million steps."""
    for tag, limit in ((b"link", MAX_URDF_LINKS), (b"joint", MAX_URDF_JOINTS)):
        count = sum(1 for _ in re.finditer(b"<" + tag + rb"[\s/>]", data))
        if count > limit:
            raise UrdfError(f"{source}: {count} <{tag.decode()}> elements, above {limit}")


def is_robot_id(text: str) -> bool:
    return bool(ROBOT_ID.match(text))


class RobotStore:
    def __init__(self, db: Database, robots_dir: Path) -> None:
        self.db = db
        self.robots_dir = robots_dir

    def add(
        self, data: bytes, name: str | None, client: str | None = None, quota: int | None = None
    ) -> tuple[Robot, bool]:
        """Check and store a URDF; (robot, created). The same bytes again return the
        stored robot (created False). InputError naming the problem if it is not one;
        RobotQuotaError if `client` has uploaded `quota` robots (counted and stored in
        one transaction under the client's lock)."""
        check_urdf_size(data, "urdf")
        summary = check_urdf(data, "urdf")
        robot = Robot(
            id=summary.sha256,
            name=(name or summary.name or "robot")[:200],
            size_bytes=summary.size_bytes,
            joints=list(summary.joints),
            mass_kg=summary.mass_kg,
            created_at=utcnow(),
            urdf=data,
            client=client,
        )
        try:
            with self.db.session() as s:
                if quota is not None and client is not None:
                    self.db.lock(s, f"robots:{client}")
                if (stored := s.get(Robot, summary.sha256)) is not None:
                    return stored, False
                if quota is not None and client is not None:
                    count = s.scalar(
                        select(func.count()).select_from(Robot).where(Robot.client == client)
                    )
                    if int(count or 0) >= quota:
                        raise RobotQuotaError(
                            f"quota: {quota} uploaded robots for this client; delete one "
                            "(DELETE /robots/{id})"
                        )
                s.add(robot)
        except StorageError as e:  # a racing upload of the same bytes won
            if not isinstance(e.__cause__, IntegrityError):
                raise
            return self.get(summary.sha256), False
        return robot, True

    def get(self, robot_id: str) -> Robot:
        missing = RobotNotFoundError(f"robot {robot_id} not found; see GET /robots")
        return self.db.get(Robot, robot_id, missing)

    def list(self) -> Sequence[Robot]:
        with self.db.session() as s:
            return s.scalars(select(Robot).order_by(Robot.created_at.desc(), Robot.id)).all()

    def delete(self, robot_id: str) -> None:
        """Delete a robot and its materialised file; RobotInUseError while a queued or
        running job names it (checked and deleted in one transaction under the robot's
        lock, which a submission naming it takes too), RobotNotFoundError if none."""
        with self.db.session() as s:
            self.db.lock(s, f"robot:{robot_id}")
            active = s.execute(
                select(Job.id, Job.request).where(
                    Job.state.in_([JobState.QUEUED, JobState.RUNNING])
                )
            ).all()
            in_use = [job_id for job_id, request in active if request.get("robot") == robot_id]
            if in_use:
                raise RobotInUseError(
                    f"robot_id: robot {robot_id} is used by queued or running job(s) "
                    f"{', '.join(in_use[:5])}; cancel them or wait for them to finish"
                )
            gone = s.execute(delete(Robot).where(Robot.id == robot_id))
            if gone.rowcount == 0:  # type: ignore[attr-defined]
                raise RobotNotFoundError(f"robot {robot_id} not found; see GET /robots")
        if is_robot_id(robot_id):
            (self.robots_dir / f"{robot_id}.urdf").unlink(missing_ok=True)

    def urdf_file(self, robot_id: str) -> Path:
        """The robot's URDF as a local file (written once, atomically)."""
        if not is_robot_id(robot_id):
            raise InputError(f"robot: {robot_id!r} is neither a robot name nor a robot id")
        path = self.robots_dir / f"{robot_id}.urdf"
        if path.is_file():
            return path
        try:
            data = self.get(robot_id).urdf
        except RobotNotFoundError as e:
            raise InputError(f"robot: {e}") from None
        self.robots_dir.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=self.robots_dir, suffix=".tmp")
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        os.replace(tmp, path)
        return path
