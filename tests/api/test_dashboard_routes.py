"""What the dashboard reads besides the jobs API: the responses of a job's best gains,
its ros2_control export, the pages and their scripts (in-process, TestClient).

The browser itself is driven in `tests/dashboard/`.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from fastapi.testclient import TestClient

from gaintune.api.schemas import WeightsOverride
from gaintune.api.settings import Settings
from gaintune.api.worker import Worker
from gaintune.sim.actuators import actuator
from gaintune.sim.objective import ObjectiveWeights
from gaintune.sim.runner import simulate
from gaintune.sim.scenario import scenario_from_mapping
from tests.server import migrated_app

ROOT = Path(__file__).resolve().parents[2]
STEP = {"name": "step", "duration_s": 0.4, "reference": {"kind": "step", "amplitude_rad": 0.2}}
SINE = {
    "name": "sine",
    "duration_s": 0.3,
    "reference": {"kind": "sine", "amplitude_rad": 0.1, "period_s": 0.5},
}
PID_JOB = {
    "controller": "ros2_pid",
    "scenarios": [STEP, SINE],
    "iterations": 2,
    "particles": 4,
    "seed": 5,
    "robustness": False,
}


def finished(client: TestClient, settings: Settings, body: dict[str, Any]) -> str:
    job_id: str = client.post("/jobs", json=body).json()["id"]
    assert Worker(settings, "test-worker").run_one()
    assert client.get(f"/jobs/{job_id}").json()["state"] == "succeeded"
    return job_id


def test_the_responses_reproduce_the_jobs_metrics_and_thin_without_moving_samples(
    client: TestClient, settings: Settings
) -> None:
    job_id = finished(client, settings, PID_JOB)
    result = client.get(f"/jobs/{job_id}/result").json()
    full = client.get(f"/jobs/{job_id}/responses", params={"max_points": 100_000}).json()
    assert [s["name"] for s in full["scenarios"]] == ["step", "sine"]
    assert full["gains"] == result["best_gains"]
    for response in full["scenarios"]:
        # the worker scored these gains while tuning: the re-simulation must agree
        assert response["metrics"] == result["scenarios"][response["name"]]
        # an independent run of the same gains on the scenario as submitted
        scenario = scenario_from_mapping(STEP if response["name"] == "step" else SINE, "test")
        own = simulate(scenario, "ros2_pid", result["best_gains"], record=[0])
        assert np.array_equal(response["time_s"], own.time_s)
        assert np.array_equal(response["trace"]["reference_rad"], own.reference_rad)
        assert np.array_equal(response["trace"]["position_rad"], own.position_rad[0])
        assert np.array_equal(response["trace"]["torque_nm"], own.torque_nm[0])  # type: ignore[index]
        assert response["joints"] is None and response["role"] == "training"
    thin = client.get(f"/jobs/{job_id}/responses", params={"max_points": 50}).json()
    for coarse, fine in zip(thin["scenarios"], full["scenarios"], strict=True):
        assert 2 <= len(coarse["time_s"]) <= 50
        assert coarse["time_s"][0] == fine["time_s"][0]
        assert coarse["time_s"][-1] == fine["time_s"][-1]
        at = np.searchsorted(fine["time_s"], coarse["time_s"])
        assert np.array_equal(np.asarray(fine["time_s"])[at], coarse["time_s"])
        for signal in ("reference_rad", "position_rad", "torque_nm"):
            assert np.array_equal(np.asarray(fine["trace"][signal])[at], coarse["trace"][signal])


def test_each_trace_carries_the_torque_limit_the_simulation_applied(
    client: TestClient, settings: Settings
) -> None:
    # a 0.2 rad step saturates a 2 Nm limit: the peak command is the limit itself
    scenarios = [
        {**STEP, "name": "rated"},  # the paper's rated torque of the UR5's elbow
        {**STEP, "name": "command", "torque_limit_nm": 2.0},
        {**STEP, "name": "link", "torque_limit_nm": 2.0, "torque_limit_at": "link"},
    ]
    job_id = finished(client, settings, {**PID_JOB, "scenarios": scenarios})
    responses = client.get(f"/jobs/{job_id}/responses", params={"max_points": 100_000}).json()
    limits = {s["name"]: s["trace"]["torque_limit_nm"] for s in responses["scenarios"]}
    dc_gain = actuator("two_mass", 1e-3).dc_gain  # the link passes this much of the command
    assert limits == pytest.approx({"rated": 30.0, "command": 2.0, "link": 2.0 / dc_gain})
    for response in responses["scenarios"][1:]:
        peak = max(abs(t) for t in response["trace"]["torque_nm"])
        assert peak == pytest.approx(response["trace"]["torque_limit_nm"])


def test_in_arm_mode_each_joint_carries_its_own_torque_limit(
    client: TestClient, settings: Settings
) -> None:
    arm = {
        "name": "arm",
        "mode": "arm",
        "joints": ["shoulder_lift_joint", "elbow_joint"],
        "joint": "elbow_joint",
        "duration_s": 0.2,
        "reference": {"kind": "step", "amplitude_rad": 0.1},
    }
    job_id = finished(client, settings, {**PID_JOB, "scenarios": [arm], "particles": 2})
    response = client.get(f"/jobs/{job_id}/responses").json()["scenarios"][0]
    # the paper's rated torques of the UR5's shoulder lift and elbow
    assert {name: t["torque_limit_nm"] for name, t in response["joints"].items()} == {
        "shoulder_lift_joint": 85.0,
        "elbow_joint": 30.0,
    }
    assert response["trace"]["torque_limit_nm"] == 30.0


def test_responses_refuse_unknown_unfinished_jobs_and_bad_sizes_and_forget_deleted_ones(
    client: TestClient, settings: Settings
) -> None:
    assert client.get("/jobs/nope/responses").status_code == 404
    queued = client.post("/jobs", json=PID_JOB).json()["id"]
    assert client.get(f"/jobs/{queued}/responses").status_code == 409
    assert Worker(settings, "test-worker").run_one()
    bad = client.get(f"/jobs/{queued}/responses", params={"max_points": 1})
    assert bad.status_code == 422 and bad.json()["detail"][0]["field"] == "query.max_points"
    first = client.get(f"/jobs/{queued}/responses").json()
    assert client.get(f"/jobs/{queued}/responses").json() == first  # cached
    assert client.delete(f"/jobs/{queued}").status_code == 204
    assert client.get(f"/jobs/{queued}/responses").status_code == 404


def test_the_held_out_scenarios_follow_the_training_ones(
    client: TestClient, settings: Settings
) -> None:
    job_id = finished(client, settings, {**PID_JOB, "scenarios": [STEP], "validation": [SINE]})
    result = client.get(f"/jobs/{job_id}/result").json()
    responses = client.get(f"/jobs/{job_id}/responses").json()["scenarios"]
    assert [(s["name"], s["role"]) for s in responses] == [
        ("step", "training"),
        ("sine", "validation"),
    ]
    assert responses[1]["metrics"] == result["validation"]["scenarios"]["sine"]


@pytest.mark.parametrize("node", ["joint_trajectory_controller", "pid_controller"])
def test_the_ros2_control_download_is_what_gaintune_export_writes(
    client: TestClient, settings: Settings, tmp_path: Path, node: str
) -> None:
    job_id = finished(client, settings, PID_JOB)
    gains = tmp_path / "best.yaml"
    gains.write_text(client.get(f"/jobs/{job_id}/gains.yaml").text)
    command = [sys.executable, "-m", "gaintune", "export", str(gains)]
    exported = subprocess.run(
        [*command, "--format", "ros2_control", "--node", node],
        capture_output=True,
        text=True,
        cwd=ROOT,
        check=True,
    ).stdout
    download = client.get(f"/jobs/{job_id}/ros2_control.yaml", params={"node": node})
    assert download.status_code == 200
    assert download.headers["content-type"].startswith("application/yaml")
    assert node in download.headers["content-disposition"]
    assert download.text == exported
    assert yaml.safe_load(download.text)[node]["ros__parameters"]["gains"]


def test_ros2_control_refuses_other_controllers_and_unknown_nodes(
    client: TestClient, settings: Settings
) -> None:
    job_id = finished(client, settings, {**PID_JOB, "controller": "ladrc"})
    refused = client.get(f"/jobs/{job_id}/ros2_control.yaml")
    assert refused.status_code == 409
    assert refused.json()["detail"].startswith("controller: ladrc gains do not export")
    bad = client.get(f"/jobs/{job_id}/ros2_control.yaml", params={"node": "moveit"})
    assert bad.status_code == 422 and bad.json()["detail"][0]["field"] == "query.node"
    old = client.get(f"/jobs/{job_id}/ros2_control.yaml", params={"distro": "foxy"})
    assert old.status_code == 422 and old.json()["detail"][0]["field"] == "query.distro"


@pytest.mark.parametrize("node", ["joint_trajectory_controller", "pid_controller"])
def test_pid_gains_are_refused_naming_the_law_and_what_to_tune(
    client: TestClient, settings: Settings, node: str
) -> None:
    """pid's law (a filtered derivative, friction feedforward) is not control_toolbox's:
    its gains under control_toolbox's names would run another law on the robot."""
    job_id = finished(client, settings, {**PID_JOB, "controller": "pid"})
    refused = client.get(f"/jobs/{job_id}/ros2_control.yaml", params={"node": node})
    assert refused.status_code == 409
    assert refused.json()["detail"] == (
        "controller: pid gains do not export to ros2_control: pid's law (a filtered derivative "
        "and friction feedforward) is not control_toolbox's PID, which ros2_control runs; tune "
        "ros2_pid instead: submit the job again with controller ros2_pid"
    )
    assert client.get(f"/jobs/{job_id}/gains.yaml").status_code == 200  # the native file


def test_ros2_pid_gains_for_humble_are_refused_saying_why(
    client: TestClient, settings: Settings
) -> None:
    job_id = finished(client, settings, {**PID_JOB, "controller": "ros2_pid"})
    refused = client.get(f"/jobs/{job_id}/ros2_control.yaml", params={"distro": "humble"})
    assert refused.status_code == 409 and "no output clamp" in refused.json()["detail"]
    kilted = client.get(f"/jobs/{job_id}/ros2_control.yaml", params={"distro": "kilted"})
    assert kilted.status_code == 200 and "kilted" in kilted.headers["content-disposition"]


def test_a_job_shows_its_population_size_and_the_catalogue_the_weights(
    client: TestClient,
) -> None:
    inline = client.post("/jobs", json=PID_JOB).json()
    assert inline["particles"] == 4
    study = client.post("/jobs", json={"controller": "pid", "study": "examples/quick"}).json()
    quick = yaml.safe_load((ROOT / "studies/examples/quick.yaml").read_text())
    assert study["particles"] == quick["optimizer"]["particles"]
    listed = {j["id"]: j for j in client.get("/jobs").json()["data"]}
    assert listed[inline["id"]]["particles"] == 4
    weights = client.get("/scenarios").json()["weights"]
    assert weights == json.loads(json.dumps(ObjectiveWeights().__dict__))


def test_the_catalogue_gives_each_study_the_settings_a_job_on_it_runs_with(
    client: TestClient,
) -> None:
    catalogue = client.get("/scenarios").json()
    settings = catalogue["study_settings"]
    assert set(settings) == set(catalogue["studies"])
    quick = yaml.safe_load((ROOT / "studies/examples/quick.yaml").read_text())
    assert settings["examples/quick"] == {
        "optimizer": quick["optimizer"]["name"],
        "iterations": quick["optimizer"]["iterations"],
        "particles": quick["optimizer"]["particles"],
        "seed": quick["seed"],
        "strategy": "shared",
        "weights": {**catalogue["weights"], **quick["objective"]["weights"]},
        "controllers": quick["controllers"],
        "robustness": True,
    }
    assert len({(s["iterations"], s["particles"]) for s in settings.values()}) > 1
    for name, study in settings.items():  # what the queue makes of a request without them
        job = client.post("/jobs", json={"controller": study["controllers"][0], "study": name})
        assert job.status_code == 201, (name, job.text)
        queued = job.json()
        assert queued["optimizer"] == study["optimizer"], name
        assert queued["particles"] == study["particles"], name
        total = queued["progress"]["total"]
        if study["strategy"] == "shared":
            assert total == study["iterations"], name
        else:  # the iterations of each joint, one joint after another
            assert total % study["iterations"] == 0 and total > study["iterations"], name


def test_the_request_names_every_objective_weight_and_a_bad_one_by_its_field(
    client: TestClient,
) -> None:
    assert set(WeightsOverride.model_fields) == set(ObjectiveWeights().__dict__)
    for weights, field in [
        ({"rise_time": -1.0}, "weights.rise_time"),
        ({"rise_tim": 1.0}, "weights.rise_tim"),
        ({"rise_time_scale_s": 0.0}, "weights"),
    ]:
        body = {"controller": "pid", "study": "examples/quick", "weights": weights}
        refused = client.post("/jobs", json=body)
        assert refused.status_code == 422, refused.text
        assert refused.json()["detail"][0]["field"].startswith(field), refused.text


def test_the_pages_and_their_scripts_are_served_from_the_package(client: TestClient) -> None:
    for path, marker in [
        ("/", "jobs.js"),
        ("/ui/jobs/any-id", "job.js"),
        ("/ui/compare", "compare.js"),
        ("/ui/submit", "submit.js"),
    ]:
        page = client.get(path)
        assert page.status_code == 200 and page.headers["content-type"].startswith("text/html")
        assert marker in page.text
    for script in ("common.js", "charts.js", "jobs.js", "job.js", "compare.js", "submit.js"):
        served = client.get(f"/ui/static/{script}")
        assert served.status_code == 200
        assert served.text == (ROOT / "gaintune/api/dashboard/static" / script).read_text()
    plotly = client.get("/ui/vendor/plotly.min.js")
    assert plotly.status_code == 200 and plotly.text.lstrip().startswith("/**\n* plotly.js v")
    assert client.get("/ui/static/../main.py").status_code == 404
    assert "/ui/jobs/{job_id}" not in client.get("/openapi.json").json()["paths"]


def test_pages_hold_no_data_so_a_protected_service_shows_nothing_without_the_token(
    tmp_path: Path,
) -> None:
    settings = Settings(
        data_dir=tmp_path,
        db_url=f"sqlite:///{tmp_path / 'jobs.sqlite'}",
        api_token="s3cret",
        protect_reads=True,
    )
    with TestClient(migrated_app(settings)) as c:
        job_id = c.post("/jobs", json=PID_JOB, headers={"Authorization": "Bearer s3cret"}).json()[
            "id"
        ]
        page = c.get(f"/ui/jobs/{job_id}")
        assert page.status_code == 200 and job_id not in page.text
        assert page.text == c.get("/ui/jobs/another").text  # a shell: the same for every job
        for path in ("/jobs", f"/jobs/{job_id}", f"/jobs/{job_id}/responses"):
            assert c.get(path).status_code == 401, path
        assert c.get(f"/jobs/{job_id}/ros2_control.yaml").status_code == 401
