"""A joint-by-joint job through the service: its progress counts every joint's
iterations and its YAML holds one gain block per joint."""

from __future__ import annotations

import yaml
from fastapi.testclient import TestClient

from gaintune.api.models import JobState
from gaintune.api.settings import Settings
from gaintune.api.store import JobStore
from gaintune.api.worker import Worker
from tests.tuner.test_joints import ARM, JOINTS


def test_a_joint_by_joint_job_reports_progress_over_all_joints(
    client: TestClient, settings: Settings
) -> None:
    job = {
        "controller": "pid",
        "scenarios": [ARM],
        "iterations": 2,
        "particles": 4,
        "seed": 1,
        "robustness": False,
        "strategy": "joint_by_joint",
    }
    submitted = client.post("/jobs", json=job)
    assert submitted.status_code == 201, submitted.text
    assert submitted.json()["progress"]["total"] == 4
    bad = client.post("/jobs", json={**job, "scenarios": [{"name": "j"}]})
    assert bad.status_code == 422 and "joint_by_joint tunes arm scenarios" in bad.json()["detail"]
    worker = Worker(settings, "w")
    assert worker.run_one()
    done = JobStore(worker.db).get(submitted.json()["id"])
    assert done.state == JobState.SUCCEEDED, done.error
    assert [h["iteration"] for h in done.history] == [1, 2, 3, 4]
    gains = yaml.safe_load(client.get(f"/jobs/{done.id}/gains.yaml").text)
    assert list(gains["gains"]) == JOINTS and gains["strategy"] == "joint_by_joint"
    # pid's law is not control_toolbox's (a ros2_pid file's blocks: tests/test_ros2_control.py)
    ros2 = client.get(f"/jobs/{done.id}/ros2_control.yaml")
    assert ros2.status_code == 409 and "tune ros2_pid instead" in ros2.json()["detail"]
    worker.db.dispose()
