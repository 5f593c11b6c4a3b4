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

from sqlalchemy import select
from sqlalchemy.exc import IntegrityError

from api.db import Database, StorageError
from api.models import Robot, utcnow
from sim.errors import InputError
from sim.urdf import check_urdf

ROBOT_ID = re.compile(r"^[0-9a-f]{64}$")


class RobotNotFoundError(LookupError):
    """No uploaded robot with that id (HTTP 404)."""


def is_robot_id(text: str) -> bool:
    return bool(ROBOT_ID.match(text))


class RobotStore:
    def __init__(self, db: Database, robots_dir: Path) -> None:
        self.db = db
        self.robots_dir = robots_dir

    def add(self, data: bytes, name: str | None) -> tuple[Robot, bool]:
        """Check and store a URDF; (robot, created). The same bytes again return the
        stored robot (created False). InputError naming the problem if it is not one."""
        summary = check_urdf(data, "urdf")
        robot = Robot(
            id=summary.sha256,
            name=(name or summary.name or "robot")[:200],
            size_bytes=summary.size_bytes,
            joints=list(summary.joints),
            mass_kg=summary.mass_kg,
            created_at=utcnow(),
            urdf=data,
        )
        try:
            with self.db.session() as s:
                if (stored := s.get(Robot, summary.sha256)) is not None:
                    return stored, False
                s.add(robot)
        except StorageError as e:  # a racing upload of the same bytes won
            if not isinstance(e.__cause__, IntegrityError):
                raise
            return self.get(summary.sha256), False
        return robot, True

    def get(self, robot_id: str) -> Robot:
        with self.db.session() as s:
            robot = s.get(Robot, robot_id)
            if robot is None:
                raise RobotNotFoundError(f"robot {robot_id} not found; see GET /robots")
            return robot

    def list(self) -> Sequence[Robot]:
        with self.db.session() as s:
            return s.scalars(select(Robot).order_by(Robot.created_at.desc(), Robot.id)).all()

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
