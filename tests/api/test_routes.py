"""Every route in-process: FastAPI's TestClient on a temporary SQLite database.

Fast (not marked slow), so `make test-fast` covers the API; a job is finished by running
the worker's `run_one` in the test. The real-server tests (`test_service.py`) keep the
workers, crashes, restarts and PostgreSQL.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import yaml
from fastapi.testclient import TestClient

from gaintune.api.routes.jobs import MAX_OFFSET
from gaintune.api.settings import Settings
from gaintune.api.worker import Worker
from tests.server import migrated_app

TINY_JOB = {
    "controller": "pid",
    "scenarios": [{"name": "tiny", "duration_s": 0.3, "reference": {"kind": "step"}}],
    "optimizer": "pso",
    "iterations": 2,
    "particles": 4,
    "seed": 3,
}


def test_a_submitted_job_is_queued_listed_run_and_its_results_served(
    client: TestClient, settings: Settings
) -> None:
    created = client.post("/jobs", json=TINY_JOB)
    assert created.status_code == 201 and created.json()["state"] == "queued"
    job_id = created.json()["id"]
    listed = client.get("/jobs", params={"state": "queued"}).json()
    assert listed["count"] == 1 and listed["data"][0]["id"] == job_id
    assert client.get(f"/jobs/{job_id}/result").status_code == 409  # no result yet
    assert Worker(settings, "test-worker").run_one()
    job = client.get(f"/jobs/{job_id}").json()
    assert job["state"] == "succeeded" and job["progress"]["iteration"] == 2
    result = client.get(f"/jobs/{job_id}/result").json()
    assert set(result["best_gains"]) >= {"kp", "ki", "kd"}
    history = client.get(f"/jobs/{job_id}/history").json()
    assert history["count"] == 2
    download = client.get(f"/jobs/{job_id}/gains.yaml")
    assert download.headers["content-type"].startswith("application/yaml")
    assert "attachment" in download.headers["content-disposition"]
    assert yaml.safe_load(download.text)["controller"] == "pid"
    assert client.post(f"/jobs/{job_id}/cancel").status_code == 409  # already finished


def test_every_job_url_takes_a_unique_prefix_of_the_id(
    client: TestClient, settings: Settings
) -> None:
    job_id = client.post("/jobs", json=TINY_JOB).json()["id"]
    assert Worker(settings, "test-worker").run_one()
    prefix = job_id[:8]  # what a user copies from `gaintune jobs`
    for path in ("", "/result", "/gains.yaml", "/history"):
        assert client.get(f"/jobs/{prefix}{path}").status_code == 200, path
    # found by its prefix, and refused for its pid law (not a 404)
    ros2 = client.get(f"/jobs/{prefix}/ros2_control.yaml")
    assert ros2.status_code == 409 and "pid gains do not export" in ros2.json()["detail"]
    assert client.get(f"/jobs/{prefix}").json()["id"] == job_id
    assert client.post(f"/jobs/{prefix}/cancel").status_code == 409  # found: already finished
    assert client.delete(f"/jobs/{prefix}").status_code == 204
    assert client.get(f"/jobs/{job_id}").status_code == 404


def test_an_ambiguous_short_or_unknown_job_id_prefix_is_refused_naming_the_field(
    client: TestClient, monkeypatch: pytest.MonkeyPatch
) -> None:
    import types
    import uuid

    # chosen ids: two random uuid4s rarely share a 4-digit prefix
    ids = iter(uuid.UUID(f"abcd{n}000-0000-4000-8000-000000000000") for n in (1, 2))
    monkeypatch.setattr("gaintune.api.store.uuid", types.SimpleNamespace(uuid4=lambda: next(ids)))
    for _ in range(2):
        assert client.post("/jobs", json=TINY_JOB).status_code == 201
    monkeypatch.undo()
    ambiguous = client.get("/jobs/abcd")
    assert ambiguous.status_code == 400
    assert ambiguous.json()["detail"].startswith("job_id: 'abcd' is ambiguous")
    assert client.post("/jobs/abcd/cancel").status_code == 400
    assert client.get("/jobs/abcd1").json()["state"] == "queued"
    short = client.get("/jobs/abc")
    assert short.status_code == 422 and short.json()["detail"].startswith(
        "job_id: 'abc' is too short"
    )
    unknown = client.get("/jobs/abce/history")
    assert unknown.status_code == 404 and unknown.json()["detail"].startswith("job_id:")


def test_a_queued_job_is_cancelled_at_once(client: TestClient) -> None:
    job_id = client.post("/jobs", json=TINY_JOB).json()["id"]
    assert client.post(f"/jobs/{job_id}/cancel").json()["state"] == "cancelled"
    assert client.get("/jobs", params={"state": "cancelled"}).json()["count"] == 1


@pytest.mark.parametrize(
    ("params", "field"),
    [
        ({"offset": MAX_OFFSET + 1}, "offset"),
        ({"offset": 140556240354472469669567528960, "limit": 242}, "offset"),
        ({"limit": 0}, "limit"),
        ({"limit": 501}, "limit"),
        ({"state": "dancing"}, "state"),
    ],
)
def test_bad_list_parameters_are_a_422_naming_the_parameter(
    client: TestClient, params: dict[str, object], field: str
) -> None:
    response = client.get("/jobs", params=params)
    assert response.status_code == 422, response.text
    assert any(field in item["field"] for item in response.json()["detail"])


@pytest.mark.parametrize(
    ("body", "status", "field"),
    [
        ({**TINY_JOB, "controller": "lqr"}, 422, "controller"),
        ({**TINY_JOB, "optimizer": "annealing"}, 422, "optimizer"),
        ({**TINY_JOB, "iterations": 0}, 422, "iterations"),
        ({**TINY_JOB, "particles": 10_000, "iterations": 10_000}, 422, "budget"),
        ({**TINY_JOB, "particles": 10**6}, 422, "particles"),
        ({**TINY_JOB, "weights": {"rise_time": float("nan")}}, 422, "weights"),
        ({"controller": "pid", "study": "no/such/study"}, 422, "study"),
        ({**TINY_JOB, "scenarios": [{"control_delay_steps": 1.5}]}, 422, "control_delay_steps"),
        ({**TINY_JOB, "constraints": {"no_such": {"max": 1}}}, 422, "constraints"),
        ({**TINY_JOB, "constraints": {"delay_margin_steps": {"max": 2}}}, 422, "constraints"),
        ({**TINY_JOB, "validation": [{"file": "x.yaml"}]}, 422, "validation.0.file"),
        ({**TINY_JOB, "cvar_fraction": 0}, 422, "cvar_fraction"),
        ({**TINY_JOB, "scenarios": [{"vary": {"inertia_mismatch": [-1]}}]}, 422, "vary"),
    ],
)
def test_bad_submissions_are_a_4xx_naming_the_field(
    client: TestClient, body: dict[str, object], status: int, field: str
) -> None:
    response = client.post(
        "/jobs",
        content=json.dumps(body, allow_nan=True),
        headers={"content-type": "application/json"},
    )
    assert response.status_code == status, response.text
    assert field in json.dumps(response.json()["detail"])


def test_unknown_jobs_malformed_json_and_oversized_bodies(client: TestClient) -> None:
    for path in ("/jobs/not-a-job", "/jobs/not-a-job/result", "/jobs/not-a-job/history"):
        assert client.get(path).status_code == 404, path
    assert client.post("/jobs/not-a-job/cancel").status_code == 404
    malformed = client.post(
        "/jobs", content=b'{"controller": ', headers={"content-type": "application/json"}
    )
    assert malformed.status_code == 422
    huge = client.post(
        "/jobs", content=b"x" * (300 * 1024), headers={"content-type": "application/json"}
    )
    assert huge.status_code == 413 and "body" in huge.json()["detail"]


def test_a_token_guards_mutations_and_optionally_reads(tmp_path: Path) -> None:
    url = f"sqlite:///{tmp_path / 'jobs.sqlite'}"
    settings = Settings(data_dir=tmp_path, db_url=url, api_token="s3cret")
    with TestClient(migrated_app(settings)) as c:
        refused = c.post("/jobs", json=TINY_JOB)
        assert refused.status_code == 401
        # the answer says how to send the token, under the variable's name
        assert refused.json()["detail"].startswith("authorization: send")
        assert "GAINTUNE_API_TOKEN" in refused.json()["detail"]
        assert "Authorization: Bearer" in refused.json()["detail"]
        wrong = {"Authorization": "Bearer wrong"}
        assert c.post("/jobs", json=TINY_JOB, headers=wrong).status_code == 401
        right = {"Authorization": "Bearer s3cret"}
        job_id = c.post("/jobs", json=TINY_JOB, headers=right).json()["id"]
        assert c.get(f"/jobs/{job_id}").status_code == 200  # reads open by default
    guarded = Settings(data_dir=tmp_path, db_url=url, api_token="s3cret", protect_reads=True)
    with TestClient(migrated_app(guarded)) as c:
        assert c.get(f"/jobs/{job_id}").status_code == 401
        assert c.get(f"/jobs/{job_id[:6]}").status_code == 401  # no probing ids by prefix
        assert c.get(f"/jobs/{job_id}", headers=right).status_code == 200


def test_catalogue_and_health(client: TestClient) -> None:
    controllers = client.get("/controllers").json()
    assert [c["name"] for c in controllers] == ["pid", "smc", "ladrc", "dosmc", "ros2_pid"]
    # the dashboard offers the ros2_control download for these only
    assert [c["name"] for c in controllers if c["ros2_control"]] == ["ros2_pid"]
    catalogue = client.get("/scenarios").json()
    assert "examples/quick" in catalogue["studies"]
    assert "duration_s" in catalogue["scenario_schema"]["properties"]
    health = client.get("/healthz").json()
    assert health["status"] == "ok"


def test_a_retried_submission_with_its_idempotency_key_returns_the_same_job(
    client: TestClient,
) -> None:
    key = {"Idempotency-Key": "retry-7f3a"}
    first = client.post("/jobs", json=TINY_JOB, headers=key)
    again = client.post("/jobs", json=TINY_JOB, headers=key)
    assert first.status_code == 201 and "Idempotent-Replayed" not in first.headers
    assert again.status_code == 200 and again.headers["Idempotent-Replayed"] == "true"
    assert again.json()["id"] == first.json()["id"]
    assert client.get("/jobs").json()["count"] == 1
    other = client.post("/jobs", json={**TINY_JOB, "seed": 4}, headers=key)
    assert other.status_code == 409 and "Idempotency-Key" in other.json()["detail"]
    without_key = [client.post("/jobs", json=TINY_JOB).json()["id"] for _ in range(2)]
    assert len(set(without_key)) == 2  # no key: every submission is a job
    bad = client.post("/jobs", json=TINY_JOB, headers={"Idempotency-Key": "x" * 201})
    assert bad.status_code == 422
    assert any("Idempotency-Key" in item["field"] for item in bad.json()["detail"])


def test_only_a_finished_job_can_be_deleted(client: TestClient) -> None:
    job_id = client.post("/jobs", json=TINY_JOB).json()["id"]
    refused = client.delete(f"/jobs/{job_id}")
    assert refused.status_code == 409 and "cancel it" in refused.json()["detail"]
    client.post(f"/jobs/{job_id}/cancel")
    assert client.delete(f"/jobs/{job_id}").status_code == 204
    assert client.get(f"/jobs/{job_id}").status_code == 404
    assert client.delete(f"/jobs/{job_id}").status_code == 404


def test_prune_deletes_old_finished_jobs_and_refuses_a_bad_age(
    client: TestClient, settings: Settings
) -> None:
    import subprocess
    import sys

    from tests.conftest import ROOT

    job_id = client.post("/jobs", json=TINY_JOB).json()["id"]
    client.post(f"/jobs/{job_id}/cancel")
    command = [sys.executable, "-m", "gaintune", "prune", "--db", settings.database_url]
    kept = subprocess.run([*command, "--older-than", "1d"], cwd=ROOT, capture_output=True)
    assert kept.returncode == 0 and b"deleted 0 finished job(s)" in kept.stdout
    gone = subprocess.run([*command, "--older-than", "0s"], cwd=ROOT, capture_output=True)
    assert gone.returncode == 0 and b"deleted 1 finished job(s)" in gone.stdout
    assert client.get(f"/jobs/{job_id}").status_code == 404
    bad = subprocess.run([*command, "--older-than", "soon"], cwd=ROOT, capture_output=True)
    assert bad.returncode == 2 and bad.stderr.decode().count("\n") == 1  # one line
    assert b"--older-than" in bad.stderr and b"Traceback" not in bad.stderr


def test_metrics_count_jobs_requests_queue_wait_and_iterations(
    client: TestClient, settings: Settings
) -> None:
    from prometheus_client.parser import text_string_to_metric_families

    client.post("/jobs", json=TINY_JOB)
    assert Worker(settings, "test-worker").run_one()
    client.post("/jobs", json=TINY_JOB)
    response = client.get("/metrics")
    assert response.status_code == 200 and response.headers["content-type"].startswith("text/")
    samples = {
        (sample.name, tuple(sorted(sample.labels.items()))): sample.value
        for family in text_string_to_metric_families(response.text)
        for sample in family.samples
    }
    assert samples[("gaintune_jobs", (("state", "succeeded"),))] == 1
    assert samples[("gaintune_jobs", (("state", "queued"),))] == 1
    assert samples[("gaintune_queue_wait_seconds_count", ())] == 1
    assert samples[("gaintune_iteration_seconds_count", ())] == 1
    posted = (("method", "POST"), ("route", "/jobs"), ("status", "201"))
    assert samples[("gaintune_request_seconds_count", posted)] == 2


def test_every_answer_carries_a_request_id_and_logs_are_json_lines(
    client: TestClient, caplog: pytest.LogCaptureFixture
) -> None:
    import logging

    from gaintune.api.observability import JsonLogFormatter

    given = client.get("/healthz", headers={"X-Request-ID": "trace-42"})
    assert given.headers["x-request-id"] == "trace-42"
    made = client.get("/healthz", headers={"X-Request-ID": "not valid\\n"})
    assert len(made.headers["x-request-id"]) == 32  # refused, a fresh one instead
    with caplog.at_level(logging.INFO, logger="gaintune.api"):
        client.get("/jobs/not-a-job", headers={"X-Request-ID": "trace-43"})
    record = next(r for r in caplog.records if getattr(r, "path", None) == "/jobs/not-a-job")
    line = json.loads(JsonLogFormatter().format(record))
    assert line["status"] == 404 and line["method"] == "GET" and line["message"] == "request"
    job_line = logging.LogRecord("gaintune.worker", logging.INFO, "", 0, "job", None, None)
    job_line.job_id = "1234"
    assert json.loads(JsonLogFormatter().format(job_line))["job_id"] == "1234"


def test_every_answer_says_how_long_the_server_took_before_its_headers(
    client: TestClient,
) -> None:
    import time

    for path in ("/healthz", "/jobs", "/jobs/not-a-job", "/"):
        start = time.perf_counter()
        answer = client.get(path)
        measured_ms = 1000 * (time.perf_counter() - start)
        name, _, duration = answer.headers["server-timing"].partition(";dur=")
        assert name == "app" and 0.0 <= float(duration) <= measured_ms, path


def test_a_client_beyond_its_request_rate_gets_429_with_retry_after(tmp_path: Path) -> None:
    limited = Settings(
        data_dir=tmp_path, db_url=f"sqlite:///{tmp_path / 'j.sqlite'}", rate_limit_per_minute=5
    )
    app = migrated_app(limited)
    with TestClient(app, client=("10.0.0.1", 5000)) as c:
        assert all(c.get("/controllers").status_code == 200 for _ in range(5))
        refused = c.get("/controllers")
        assert refused.status_code == 429 and "rate limit" in refused.json()["detail"]
        assert int(refused.headers["retry-after"]) >= 1
        assert c.get("/healthz").status_code == 200  # probes are not limited
        # a bucket per address, before authentication: a new token buys no new bucket
        other = c.get("/controllers", headers={"Authorization": "Bearer another-client"})
        assert other.status_code == 429
    with TestClient(app, client=("10.0.0.2", 5000)) as elsewhere:
        assert elsewhere.get("/controllers").status_code == 200


def test_a_client_at_its_job_quota_gets_429_until_one_is_done(tmp_path: Path) -> None:
    quota = Settings(
        data_dir=tmp_path, db_url=f"sqlite:///{tmp_path / 'j.sqlite'}", max_queued_jobs=2
    )
    with TestClient(migrated_app(quota)) as c:
        key = {"Idempotency-Key": "first"}
        first = c.post("/jobs", json=TINY_JOB, headers=key).json()["id"]
        c.post("/jobs", json=TINY_JOB)
        refused = c.post("/jobs", json=TINY_JOB)
        assert refused.status_code == 429 and "quota" in refused.json()["detail"]
        assert refused.headers["retry-after"] == "30"
        assert c.post("/jobs", json=TINY_JOB, headers=key).status_code == 200  # a retry
        c.post(f"/jobs/{first}/cancel")
        assert c.post("/jobs", json=TINY_JOB).status_code == 201


def test_a_job_past_its_wall_clock_cap_fails_with_its_best_so_far(tmp_path: Path) -> None:
    capped = Settings(
        data_dir=tmp_path, db_url=f"sqlite:///{tmp_path / 'j.sqlite'}", max_job_seconds=60
    )
    with TestClient(migrated_app(capped)) as c:
        job_id = c.post("/jobs", json={**TINY_JOB, "iterations": 50}).json()["id"]

        def clock() -> float:  # still until the first iteration is saved, then past the cap
            return 0.0 if worker.store.get(job_id).iteration == 0 else 3600.0

        worker = Worker(capped, "test-worker", clock)
        assert worker.run_one()
        job = c.get(f"/jobs/{job_id}").json()
        assert job["state"] == "failed" and "GAINTUNE_MAX_JOB_SECONDS" in job["error"]
        assert job["progress"]["iteration"] == 1
        assert c.get(f"/jobs/{job_id}/result").json()["best_gains"]
        assert c.get(f"/jobs/{job_id}/gains.yaml").status_code == 200


def test_a_local_robust_study_is_tuned_on_the_server_as_it_would_be_locally(
    client: TestClient, settings: Settings, tmp_path: Path
) -> None:
    """`gaintune submit my_study.yaml` sends the matrix unexpanded, the constraints, the
    validation scenarios and the survival definition; the server builds the same run."""
    from gaintune.api.schemas import JobCreate
    from gaintune.api.specs import build_spec
    from gaintune.remote_commands import study_request
    from gaintune.tuner.study import load_study

    (tmp_path / "base.yaml").write_text(yaml.safe_dump({"duration_s": 0.3}))
    study = tmp_path / "robust.yaml"
    study.write_text(
        yaml.safe_dump(
            {
                "scenarios": [
                    {
                        "file": "base.yaml",
                        "set": {"name": "m"},
                        "vary": {"control_delay_steps": [0, 1]},
                    },
                    {
                        "name": "drawn",
                        "duration_s": 0.3,
                        "vary": {"inertia_mismatch": {"low": 0.5, "high": 2}, "sample": 2},
                    },
                ],
                "validation": [{"name": "held", "duration_s": 0.3, "inertia_mismatch": 3.0}],
                "constraints": {"saturated_fraction": {"max": 0.5}},
                "objective": {"aggregate": "cvar", "cvar_fraction": 0.5},
                "survival": {"variation_factor": 4.0},
                "optimizer": {"particles": 3, "iterations": 2},
                "robustness": False,
                "seed": 7,
            }
        )
    )
    request = {"controller": "pid", **study_request(str(study))}
    remote = build_spec(JobCreate.model_validate(request), settings.studies_dir)
    local = load_study(study).tune_spec("pid")
    assert remote.fingerprint() == local.fingerprint()  # scenarios, ranking, budget, seed
    assert remote.validation == local.validation and remote.survival == local.survival
    assert len(remote.scenarios) == 4 and remote.robustness is False
    job_id = client.post("/jobs", json=request).json()["id"]
    assert Worker(settings, "test-worker").run_one()
    result = client.get(f"/jobs/{job_id}/result").json()
    assert result["constraints"]["satisfied"] in (True, False)
    assert set(result["validation"]["scenarios"]) == {"held"}
    assert result["robustness"] is None
