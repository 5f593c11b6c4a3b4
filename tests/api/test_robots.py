"""Uploaded URDFs: content-addressed, checked in the request, named by a job that a
worker then tunes on that robot."""

from __future__ import annotations

import hashlib
from pathlib import Path

import pytest
import yaml
from fastapi.testclient import TestClient

from gaintune.api.models import JobState
from gaintune.api.settings import Settings
from gaintune.api.store import JobStore
from gaintune.api.worker import Worker
from tests.api.conftest import wait_for
from tests.robots.two_link import TwoLink
from tests.server import migrated_app, start_server
from tests.test_urdf import HOSTILE

ARM = TwoLink()
XML = {"Content-Type": "application/xml"}
ELBOW_JOB = {
    "controller": "pid",
    "scenarios": [
        {
            "name": "elbow-step",
            "joint": "elbow",
            "duration_s": 0.5,
            "payload": None,
            "reference": {"kind": "step", "amplitude_rad": 0.3, "start_s": 0.05},
        }
    ],
    "iterations": 3,
    "particles": 6,
    "seed": 4,
    "robustness": False,
}


def test_a_urdf_is_stored_by_its_sha256_and_read_back(client: TestClient) -> None:
    data = ARM.urdf().encode()
    created = client.post("/robots?name=bench%20arm", content=data, headers=XML)
    assert created.status_code == 201, created.text
    body = created.json()
    assert body["id"] == hashlib.sha256(data).hexdigest()
    assert body["name"] == "bench arm"
    assert body["joints"] == ["shoulder", "elbow"]
    assert body["mass_kg"] == pytest.approx(ARM.m1_kg + ARM.m2_kg)
    assert created.headers["location"] == f"/robots/{body['id']}"
    again = client.post("/robots", content=data, headers=XML)
    assert again.status_code == 200 and again.json()["id"] == body["id"]
    assert [r["id"] for r in client.get("/robots").json()] == [body["id"]]
    assert client.get(f"/robots/{body['id']}").json() == body
    assert client.get(f"/robots/{body['id']}/urdf").content == data
    missing = client.get("/robots/" + "0" * 64)
    assert missing.status_code == 404 and "robot_id" in missing.json()["detail"]


@pytest.mark.parametrize("case", list(HOSTILE))
def test_a_hostile_or_broken_urdf_is_a_422_naming_the_problem(
    client: TestClient, case: str
) -> None:
    text, message = HOSTILE[case]
    answer = client.post("/robots", content=text.encode(), headers=XML)
    assert answer.status_code == 422, answer.text
    assert message in answer.json()["detail"]
    assert client.get("/robots").json() == []


def test_a_50_mb_upload_is_a_413_declared_or_streamed(client: TestClient) -> None:
    big = b"<robot>" + b" " * (50 * 1024 * 1024) + b"</robot>"
    declared = client.post("/robots", content=big, headers=XML)
    assert declared.status_code == 413

    def chunks() -> object:
        for _ in range(50):
            yield b" " * (1024 * 1024)

    streamed = client.post("/robots", content=chunks(), headers=XML)  # type: ignore[arg-type]
    assert streamed.status_code == 413
    assert "body" in streamed.json()["detail"]


def test_inline_scenarios_cannot_point_at_a_file_on_the_server(client: TestClient) -> None:
    job = {
        "controller": "pid",
        "scenarios": [{"robot": {"urdf": "/etc/passwd"}, "joint": "elbow"}],
        "iterations": 1,
        "particles": 2,
    }
    answer = client.post("/jobs", json=job)
    assert answer.status_code == 422
    assert answer.json()["detail"].startswith("scenarios.0.robot: inline scenarios cannot")
    unknown = client.post("/jobs", json={**job, "scenarios": [{}], "robot": "f" * 64})
    assert unknown.status_code == 422
    assert "robot: robot fff" in unknown.json()["detail"]


def test_a_job_on_an_uploaded_robot_is_tuned_by_a_worker(
    client: TestClient, settings: Settings
) -> None:
    robot_id = client.post("/robots", content=ARM.urdf().encode(), headers=XML).json()["id"]
    submitted = client.post("/jobs", json={**ELBOW_JOB, "robot": robot_id})
    assert submitted.status_code == 201, submitted.text
    # a worker with an empty robots folder: it materialises the URDF from the database
    (settings.robots_dir / f"{robot_id}.urdf").unlink()
    worker = Worker(settings, "w")
    assert worker.run_one()
    stored = JobStore(worker.db).get(submitted.json()["id"])
    assert stored.state == JobState.SUCCEEDED, stored.error
    gains = client.get(f"/jobs/{stored.id}/gains.yaml").text
    assert f"sha256: {robot_id}" in gains
    assert "joints:\n- elbow" in gains
    worker.db.dispose()


def test_the_upload_needs_the_token_when_one_is_set(settings: Settings) -> None:

    guarded = settings.model_copy(update={"api_token": "s3cret"})
    with TestClient(migrated_app(guarded)) as c:
        assert c.post("/robots", content=ARM.urdf().encode(), headers=XML).status_code == 401
        ok = c.post(
            "/robots",
            content=ARM.urdf().encode(),
            headers={**XML, "Authorization": "Bearer s3cret"},
        )
        assert ok.status_code == 201


def test_a_real_server_refuses_a_bomb_then_tunes_on_the_uploaded_robot(tmp_path: Path) -> None:
    """Over HTTP, against `gaintune serve` with a worker: the entity bomb is a 422 and
    the server keeps answering; the real URDF's job succeeds with gains for its joint."""
    server = start_server(tmp_path, workers=1)
    try:
        with server.client() as c:
            text, message = HOSTILE["entity expansion"]
            answer = c.post("/robots", content=text.encode(), headers=XML)
            assert answer.status_code == 422 and message in answer.json()["detail"]
            robot_id = c.post("/robots", content=ARM.urdf().encode(), headers=XML).json()["id"]
            job = c.post("/jobs", json={**ELBOW_JOB, "robot": robot_id})
            assert job.status_code == 201, job.text
            done = wait_for(c, job.json()["id"], {"succeeded", "failed"})
            assert done["state"] == "succeeded", done
            gains = yaml.safe_load(c.get(f"/jobs/{done['id']}/gains.yaml").text)
            assert gains["robot"]["sha256"] == robot_id
            assert list(gains["gains"]) == ["elbow"]
    finally:
        server.stop()
