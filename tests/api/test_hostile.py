"""Hostile inputs (issue 22), each case against a real `gaintune serve`: no request can
exhaust the service, make it read a file it names, or get a 500.

The servers here run no worker (a job stays queued): what is tested is the request.
The browser cases (CSP on the pages, /docs offline, the URDF download, Plotly text)
are in tests/dashboard/test_security.py; the hostile work (a cancel and a deadline
inside a huge iteration, a cancel whose worker was SIGKILLed, workers of a SIGKILLed
serve) in tests/api/test_hostile_worker.py, whose servers run workers.
"""

from __future__ import annotations

import json
import random
import resource
import signal
import socket
import time
import types
import typing
from collections.abc import Callable, Iterator
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import httpx
import pytest
from pydantic import BaseModel

from gaintune.api.inline import MAX_DEPTH, MAX_EXPANDED_VALUES, MAX_NAME_CHARS
from gaintune.api.robots import MAX_URDF_JOINTS, MAX_URDF_LINKS
from gaintune.api.schemas import STUDY_NAME_CHARS, JobCreate
from gaintune.sim.scenario import Scenario
from gaintune.sim.urdf import MAX_URDF_BYTES
from tests.robots.two_link import TwoLink
from tests.server import ServerProcess, start_server

pytestmark = pytest.mark.slow

XML = {"Content-Type": "application/xml"}
STEP = {"kind": "step", "amplitude_rad": 0.1}
# 0.5 s at 1 kHz, 2 physics sub-steps: 1000 physics steps a run
SMALL_SCENARIO = {"name": "small", "duration_s": 0.5, "physics_substeps": 2, "reference": STEP}
SMALL_JOB: dict[str, Any] = {
    "controller": "pid",
    "scenarios": [SMALL_SCENARIO],
    "iterations": 3,
    "particles": 4,
    "seed": 1,
    "robustness": False,
}
SMALL_JOB_STEPS = (4 * 3 + 1) * 1000  # (particles x iterations + the best) x steps of a run
QUICK = 10.0  # seconds: every refusal here comes well within it (the old code took minutes)


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[ServerProcess]:
    s = start_server(tmp_path_factory.mktemp("hostile"), workers=0)
    yield s
    s.stop()


@pytest.fixture(scope="module")
def tight(tmp_path_factory: pytest.TempPathFactory) -> Iterator[ServerProcess]:
    """A server with small quotas and a budget that SMALL_JOB fills exactly."""
    s = start_server(
        tmp_path_factory.mktemp("tight"),
        workers=0,
        GAINTUNE_MAX_QUEUED_JOBS="10",
        GAINTUNE_MAX_ROBOTS="2",
        GAINTUNE_MAX_JOB_STEPS=str(SMALL_JOB_STEPS),
    )
    yield s
    s.stop()


def post_job(
    server: ServerProcess, job: dict[str, Any], timeout_s: float = QUICK
) -> httpx.Response:
    with httpx.Client(base_url=server.url, timeout=timeout_s) as client:
        return client.post("/jobs", json=job)


def refused(answer: httpx.Response, field: str, status: int = 422) -> str:
    """The detail of a refusal naming `field` (a 4xx with a JSON detail, never a 500)."""
    assert answer.status_code == status, (answer.status_code, answer.text[:500])
    detail = json.dumps(answer.json()["detail"])
    assert field in detail, detail[:500]
    return detail


def with_scenario(**fields: Any) -> dict[str, Any]:
    return {**SMALL_JOB, "scenarios": [{**SMALL_SCENARIO, **fields}]}


def still_healthy(server: ServerProcess) -> None:
    assert httpx.get(f"{server.url}/healthz", timeout=5).json()["status"] == "ok"


def rss_mb(server: ServerProcess) -> float:
    status = Path(f"/proc/{server.process.pid}/status").read_text()
    line = next(li for li in status.splitlines() if li.startswith("VmRSS:"))
    return int(line.split()[1]) / 1024


# -- 1. sizes, checked before any work --------------------------------------------------


@pytest.mark.parametrize("fields", [63, 64])
def test_a_vary_block_of_many_two_value_fields_is_refused_at_once(
    server: ServerProcess, fields: int
) -> None:
    """2**64 wraps to 0 in int64 (the old check passed it and expanded until OOM)."""
    before = rss_mb(server)
    vary = {f"noise.f{i}": [0.0, 1.0] for i in range(fields)}
    answer = post_job(server, with_scenario(vary=vary))
    detail = refused(answer, "scenarios.0.vary")
    assert str(2**fields) in detail
    assert rss_mb(server) < before + 50
    still_healthy(server)


def test_a_matrix_at_the_scenario_limit_is_accepted_and_one_past_it_refused(
    server: ServerProcess,
) -> None:
    at_limit = {
        "inertia_mismatch": [1.0 + i / 64 for i in range(64)],
        "control_delay_steps": list(range(64)),
    }
    small = {**SMALL_SCENARIO, "duration_s": 0.02}
    accepted = post_job(server, {**SMALL_JOB, "scenarios": [{**small, "vary": at_limit}]}, 60)
    assert accepted.status_code == 201, accepted.text[:500]
    past = {**at_limit, "control_delay_steps": list(range(65))}
    refused(post_job(server, {**SMALL_JOB, "scenarios": [{**small, "vary": past}]}), "4160")


def test_matrices_are_counted_across_entries_before_any_is_built(server: ServerProcess) -> None:
    """Thirty-two entries of 4096 each would be 131,072 scenarios (and their names)."""
    entry = {
        **SMALL_SCENARIO,
        "vary": {
            "inertia_mismatch": [1.0 + i / 64 for i in range(64)],
            "control_delay_steps": list(range(64)),
        },
    }
    entries = [{**entry, "name": f"m{i}"} for i in range(32)]
    start = time.monotonic()
    detail = refused(post_job(server, {**SMALL_JOB, "scenarios": entries}), "scenarios")
    assert "131072" in detail and time.monotonic() - start < QUICK


@pytest.mark.parametrize("extra, status", [(0, 201), (1, 422)])
def test_scenarios_in_all_at_the_limit_are_accepted_and_one_past_refused(
    server: ServerProcess, extra: int, status: int
) -> None:
    """A matrix of 63 x 65 = 4095 and one plain entry is 4096 in all; of 64 x 64 and one,
    4097."""
    small = {**SMALL_SCENARIO, "duration_s": 0.02}
    vary = {
        "inertia_mismatch": [1.0 + i / 64 for i in range(63 + extra)],
        "control_delay_steps": list(range(65 - extra)),
    }
    matrix = {**small, "name": "m", "vary": vary}
    job = {**SMALL_JOB, "scenarios": [matrix, {**small, "name": "plain"}]}
    answer = post_job(server, job, 60)
    if status == 201:
        assert answer.status_code == 201, answer.text[:500]
    else:
        assert "4097 scenarios in all, above 4096" in refused(answer, "scenarios")


def test_expanded_values_at_the_limit_are_accepted_and_one_past_refused(
    server: ServerProcess,
) -> None:
    """A table reference of L samples in a matrix of 40 is 40 x (L + 3) values."""
    copies = 40
    samples = MAX_EXPANDED_VALUES // copies - 3  # + name, duration_s, reference.kind

    def job(count: int) -> dict[str, Any]:
        table = {"kind": "table", "position_rad": [0.0] * samples}
        scenario = {
            "name": "table",
            "duration_s": 0.01 * count,
            "reference": table,
            "vary": {"control_delay_steps": list(range(count))},
        }
        return {**SMALL_JOB, "scenarios": [scenario], "particles": 1, "iterations": 1}

    accepted = post_job(server, job(copies), 60)
    assert accepted.status_code == 201, accepted.text[:300]
    refused(post_job(server, job(copies + 1)), str(MAX_EXPANDED_VALUES))


@pytest.mark.parametrize("count, status", [(32, 201), (33, 422)])
def test_scenario_and_validation_lists_at_and_past_their_length(
    server: ServerProcess, count: int, status: int
) -> None:
    entries = [{**SMALL_SCENARIO, "name": f"s{i}"} for i in range(count)]
    validation = [{**SMALL_SCENARIO, "name": f"v{i}"} for i in range(count)]
    answer = post_job(server, {**SMALL_JOB, "scenarios": entries}, 60)
    assert answer.status_code == status, answer.text[:300]
    held_out = post_job(server, {**SMALL_JOB, "validation": validation}, 60)
    assert held_out.status_code == status, held_out.text[:300]


@pytest.mark.parametrize(
    "name, accepted",
    [
        ("n" * MAX_NAME_CHARS, True),
        ("n" * (MAX_NAME_CHARS + 1), False),
        ("nul\x00byte", False),
        ("new\nline", False),
    ],
)
def test_scenario_names_have_a_length_and_no_control_characters(
    server: ServerProcess, name: str, accepted: bool
) -> None:
    answer = post_job(server, with_scenario(name=name))
    if accepted:
        assert answer.status_code == 201, answer.text[:300]
    else:
        refused(answer, "scenarios.0.name")


@pytest.mark.parametrize(
    "study",
    [
        "s" * STUDY_NAME_CHARS,
        "s" * (STUDY_NAME_CHARS + 1),
        "s" * 251,
        "examples/quick\x00",
        "a/" * 125_000,
        "../../etc/passwd",
        "/etc/passwd",
        "examples/../../README",
    ],
)
def test_a_study_name_is_a_422_naming_the_study_within_a_second(
    server: ServerProcess, study: str
) -> None:
    """A long name or a NUL byte gave a 500; "a/" x 125,000 a 500 after 26 s. A name at
    the length limit is looked up (no such study), one past it is refused for its length."""
    start = time.monotonic()
    detail = refused(post_job(server, {"controller": "pid", "study": study}), "study")
    assert time.monotonic() - start < 1.0
    if study == "s" * STUDY_NAME_CHARS:
        assert "unknown study" in detail, detail[:300]
    elif len(study) > STUDY_NAME_CHARS:
        assert f"at most {STUDY_NAME_CHARS} characters" in detail, detail[:300]
    still_healthy(server)


def chain_urdf(links: int, duplicate: str | None = None) -> bytes:
    """A chain of `links` links, one revolute joint then fixed ones (pinocchio merges
    them); only the first two links have mass (a 20,000-link file stays under 4 MiB)."""
    inertial = (
        '<inertial><mass value="1"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" '
        'izz="0.01"/></inertial>'
    )
    parts = ['<robot name="chain">']
    names = [f"l{i}" for i in range(links)]
    if duplicate == "link":
        names[-1] = names[0]
    parts += [f'<link name="{n}">{inertial if i < 2 else ""}</link>' for i, n in enumerate(names)]
    parts.append(
        '<joint name="j1" type="revolute"><parent link="l0"/><child link="l1"/>'
        '<axis xyz="0 0 1"/><limit effort="10" velocity="1" lower="-1" upper="1"/></joint>'
    )
    for i in range(2, links):
        name = "j1" if duplicate == "joint" and i == links - 1 else f"j{i}"
        parts.append(
            f'<joint name="{name}" type="fixed"><parent link="l{i - 1}"/><child link="l{i}"/>'
            "</joint>"
        )
    parts.append("</robot>")
    data = "".join(parts).encode()
    assert len(data) < MAX_URDF_BYTES  # the size limit is not what refuses it
    return data


@pytest.mark.parametrize(
    "links, status", [(MAX_URDF_LINKS, 201), (MAX_URDF_LINKS + 1, 422), (20_000, 422)]
)
def test_a_urdf_at_the_link_limit_is_accepted_past_it_refused_at_once(
    server: ServerProcess, links: int, status: int
) -> None:
    """20,000 links took 144 s of a request thread (a quadratic duplicate check)."""
    start = time.monotonic()
    with httpx.Client(base_url=server.url, timeout=QUICK) as client:
        answer = client.post("/robots", content=chain_urdf(links), headers=XML)
    assert answer.status_code == status, answer.text[:300]
    if status == 422:
        assert "link" in answer.json()["detail"]
        assert time.monotonic() - start < 2.0


@pytest.mark.parametrize("joints, status", [(MAX_URDF_JOINTS, 201), (MAX_URDF_JOINTS + 1, 422)])
def test_a_urdf_at_the_joint_limit_is_accepted_past_it_refused(
    server: ServerProcess, joints: int, status: int
) -> None:
    """Every <joint> tag counts, a transmission's too (the arm's own, then the rest)."""
    arm = TwoLink(m1_kg=7.0 + joints).urdf()
    transmission = '<transmission name="t{}"><joint name="elbow"/></transmission>'
    extra = "".join(transmission.format(i) for i in range(joints - arm.count("<joint ")))
    urdf = arm.replace("</robot>", extra + "</robot>")
    with httpx.Client(base_url=server.url, timeout=QUICK) as client:
        answer = client.post("/robots", content=urdf.encode(), headers=XML)
    assert answer.status_code == status, answer.text[:300]
    if status == 422:
        assert f"{joints} <joint> elements" in answer.json()["detail"]


@pytest.mark.parametrize("size, status", [(MAX_URDF_BYTES, 201), (MAX_URDF_BYTES + 1, 413)])
def test_a_urdf_at_the_byte_limit_is_read_and_one_byte_past_it_is_a_413(
    server: ServerProcess, size: int, status: int
) -> None:
    """A URDF padded with whitespace after its root element (valid XML) to `size` bytes."""
    arm = TwoLink(m1_kg=3.5).urdf().encode()
    with httpx.Client(base_url=server.url, timeout=QUICK) as client:
        answer = client.post("/robots", content=arm + b" " * (size - len(arm)), headers=XML)
    assert answer.status_code == status, answer.text[:300]
    if status == 413:
        assert f"above {MAX_URDF_BYTES} bytes" in answer.json()["detail"]


@pytest.mark.parametrize("kind, message", [("link", "duplicate link"), ("joint", "urdf")])
def test_a_urdf_with_a_duplicate_name_is_refused(
    server: ServerProcess, kind: str, message: str
) -> None:
    """Links by `sim.urdf` (naming them), joints by pinocchio (a 422 all the same)."""
    with httpx.Client(base_url=server.url, timeout=QUICK) as client:
        answer = client.post("/robots", content=chain_urdf(50, duplicate=kind), headers=XML)
    refused(answer, message)


@pytest.mark.parametrize("levels, too_deep", [(MAX_DEPTH - 1, False), (MAX_DEPTH, True)])
def test_values_nested_past_the_depth_limit_are_refused_before_anything_else(
    server: ServerProcess, levels: int, too_deep: bool
) -> None:
    """The scalar at the bottom of `levels` mappings under `payload` sits at depth
    levels + 1 of the entry."""
    nested: Any = 0
    for _ in range(levels):
        nested = {"x": nested}
    detail = refused(post_job(server, with_scenario(payload=nested)), "payload")
    assert (f"nested deeper than {MAX_DEPTH}" in detail) == too_deep


def test_json_nested_100000_deep_is_a_4xx_not_a_crash(server: ServerProcess) -> None:
    with httpx.Client(base_url=server.url, timeout=QUICK) as client:
        for body in (b"[" * 100_000 + b"]" * 100_000, b'{"a":' * 50_000 + b"1" + b"}" * 50_000):
            answer = client.post(
                "/jobs", content=body, headers={"content-type": "application/json"}
            )
            assert 400 <= answer.status_code < 500, answer.text[:300]
    still_healthy(server)


def raw_post(
    server: ServerProcess, path: str, chunks: list[bytes], content_type: str
) -> tuple[int, bytes]:
    """POST a chunked body over a plain socket (httpx would declare its length)."""
    host, port = server.url.removeprefix("http://").split(":")
    with socket.create_connection((host, int(port)), timeout=QUICK) as s:
        head = (
            f"POST {path} HTTP/1.1\r\nHost: {host}\r\nContent-Type: {content_type}\r\n"
            "Transfer-Encoding: chunked\r\nConnection: close\r\n\r\n"
        )
        s.sendall(head.encode())
        try:
            for chunk in chunks:
                s.sendall(f"{len(chunk):x}\r\n".encode() + chunk + b"\r\n")
            s.sendall(b"0\r\n\r\n")
        except (BrokenPipeError, ConnectionResetError):
            pass  # the server answered and closed before the whole body
        answer = b""
        try:
            while piece := s.recv(65536):
                answer += piece
        except ConnectionResetError:
            pass  # closed with the rest of the body unread: the answer came first
    status = int(answer.split(b" ", 2)[1])
    return status, answer


def test_a_chunked_body_over_the_limit_is_a_413_and_at_the_limit_is_read(
    server: ServerProcess,
) -> None:
    """Without a Content-Length the limit is counted as the body streams (it was a 400)."""
    limit = 256 * 1024
    status, answer = raw_post(server, "/jobs", [b" " * 65536] * 4 + [b" "], "application/json")
    assert status == 413, answer[:300]
    assert b"body" in answer
    status, answer = raw_post(
        server, "/jobs", [b" " * 65536] * 3 + [b" " * 65535 + b"{"], "application/json"
    )
    assert status == 422, answer[:300]  # read whole: a JSON error, not a 413
    assert 4 * 65536 == limit


def test_a_declared_body_over_the_limit_is_a_413_and_at_it_is_read(server: ServerProcess) -> None:
    limit = 256 * 1024
    with httpx.Client(base_url=server.url, timeout=QUICK) as client:
        over = client.post(
            "/jobs", content=b" " * (limit + 1), headers={"content-type": "application/json"}
        )
        at = client.post(
            "/jobs", content=b" " * limit, headers={"content-type": "application/json"}
        )
    assert over.status_code == 413
    assert at.status_code == 422


# -- errors: a 4xx naming the field, or a 503 when the disk is full -----------------------


FULL_AT_BYTES = 3 * 1024 * 1024  # what the server may write to any one file


def full_disk_at(limit_bytes: int) -> Callable[[], None]:
    """In serve's process before it starts: a write past `limit_bytes` in any file fails
    with EFBIG, as on a full disk (SIGXFSZ ignored: it would kill the process instead)."""

    def limit() -> None:
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit_bytes, limit_bytes))

    return limit


def test_a_full_disk_is_a_503_and_what_was_stored_stays_readable(tmp_path: Path) -> None:
    """Jobs of ~200 kB each (random samples: no page shares them) until the database's
    files cannot grow: the refusal is a 503 saying to try again, never a 500."""
    full = start_server(
        tmp_path, workers=0, preexec=full_disk_at(FULL_AT_BYTES), GAINTUNE_MAX_QUEUED_JOBS="1000"
    )
    try:
        rng = random.Random(7)
        samples = [round(rng.uniform(-1, 1), 12) for _ in range(10_000)]
        table = {"kind": "table", "position_rad": samples}
        stored: list[str] = []
        with httpx.Client(base_url=full.url, timeout=60) as client:
            for i in range(2 * FULL_AT_BYTES // (200 * 1024)):
                answer = client.post("/jobs", json={**with_scenario(reference=table), "seed": i})
                if answer.status_code != 201:
                    break
                stored.append(answer.json()["id"])
            assert answer.status_code == 503, (answer.text[:300], full.log_tail())
            assert answer.json()["detail"] == "the database is unavailable; try again"
            assert stored, "the first job was refused: the limit is below the empty database"
            assert client.get(f"/jobs/{stored[0]}").json()["state"] == "queued"
        still_healthy(full)
        assert "Traceback" not in full.log_path.read_text()
    finally:
        full.stop()


# -- 2. paths never come from a request -------------------------------------------------


def test_vary_cannot_point_the_urdf_at_a_device_or_a_file(server: ServerProcess) -> None:
    """The server opened the path: /dev/zero grew it by 250 MB/s; whether a file exists
    leaked through the error."""
    before = rss_mb(server)
    for vary in (
        {"robot.urdf": ["/dev/zero"]},
        {"robot.urdf": ["/etc/passwd", "/no/such/file"]},
        {"robot": [{"urdf": "/dev/zero"}]},
        {"robot": ["ur5", {"urdf": "/etc/passwd"}]},
        {"robot.package_dirs": [["/etc"]]},
    ):
        detail = refused(post_job(server, with_scenario(vary=vary)), "scenarios.0.vary.robot")
        assert "cannot name" in detail and "passwd" not in detail and "zero" not in detail
    assert rss_mb(server) < before + 50
    still_healthy(server)


def string_fields(model: Any, path: tuple[str, ...] = ()) -> set[str]:
    """Every str-typed field of a pydantic model at every depth, dotted (`*` for a
    mapping's values): what could hold a path."""
    origin = typing.get_origin(model)
    if origin is typing.Annotated:
        return string_fields(typing.get_args(model)[0], path)
    if origin in (typing.Union, types.UnionType, list, tuple):
        found: set[str] = set()
        for arg in typing.get_args(model):
            if arg is not Ellipsis:
                found |= string_fields(arg, path)
        return found
    if origin is dict:
        return string_fields(typing.get_args(model)[1], (*path, "*"))
    if isinstance(model, type) and issubclass(model, BaseModel):
        found = set()
        for name, field in model.model_fields.items():
            found |= string_fields(field.annotation, (*path, name))
        return found
    return {".".join(path)} if model is str else set()


# the scenario fields that name a file on the server, and those that name something else
FILE_FIELDS = {
    "robot.urdf": "/dev/zero",
    "robot.package_dirs": ["/etc"],
    "calibration.log": "/etc/passwd",
}
NOT_FILES = {
    "name",
    "joint",
    "joints",
    "payload.frame",  # a frame of the robot's model
    "robot",  # an example-robot-data name (the registry's, or a 422)
    "robot.sha256",
    "calibration.fitted.*.unit",
    "calibration.forced",  # the lines of the checks a forced fit failed: a record only
}


def test_every_string_field_of_a_scenario_and_a_job_is_classified() -> None:
    """A new str field fails here until it is put in FILE_FIELDS (and so refused by the
    walk below) or in NOT_FILES."""
    assert string_fields(Scenario) == set(FILE_FIELDS) | NOT_FILES
    # a job's own: the study is a server-side name, the robot a name or an uploaded id
    assert string_fields(JobCreate) == {"controller", "optimizer", "robot", "study"}


def nest(path: str, value: Any) -> dict[str, Any]:
    head, _, rest = path.partition(".")
    return {head: nest(rest, value) if rest else value}


def placements(field: str, value: Any) -> Iterator[tuple[str, dict[str, Any]]]:
    """(where the refusal must point, a job) for every way a request can set `field`:
    in a scenario or a held-out one, through vary: dotted, or through vary: on each
    mapping above it."""
    parts = field.split(".")
    yield "scenarios.0." + parts[0], with_scenario(**nest(field, value))
    held_out = {**SMALL_SCENARIO, "name": "held-out", **nest(field, value)}
    yield "validation.0." + parts[0], {**SMALL_JOB, "validation": [held_out]}
    yield "scenarios.0.vary." + parts[0], with_scenario(vary={field: [value]})
    for i in range(1, len(parts)):
        above, below = ".".join(parts[:i]), ".".join(parts[i:])
        yield "scenarios.0.vary." + parts[0], with_scenario(vary={above: [nest(below, value)]})


@pytest.mark.parametrize("field", sorted(FILE_FIELDS))
def test_a_file_field_is_refused_wherever_a_request_sets_it(
    server: ServerProcess, field: str
) -> None:
    for where, job in placements(field, FILE_FIELDS[field]):
        detail = refused(post_job(server, job), where)
        assert "cannot name" in detail, (where, detail)


def test_an_entry_naming_a_scenario_file_is_refused_wherever_it_appears(
    server: ServerProcess,
) -> None:
    """A study's entry may be a file (`file:`); a request's may not, nor through vary:."""
    cases = [
        ("scenarios.0.file", with_scenario(file="/etc/passwd")),
        ("validation.0.file", {**SMALL_JOB, "validation": [{"file": "../scenarios/x.yaml"}]}),
        ("scenarios.0.vary.file", with_scenario(vary={"file": ["/etc/passwd"]})),
        ("scenarios.0.vary.payload.file", with_scenario(vary={"payload": [{"file": "/x"}]})),
    ]
    for where, job in cases:
        assert "cannot name" in refused(post_job(server, job), where)
    still_healthy(server)


# -- 3. a budget in physics steps -------------------------------------------------------


def test_the_budget_counts_control_rate_substeps_and_duration(server: ServerProcess) -> None:
    """10,000 particles x 10 iterations at 100 kHz x 100 substeps was accepted."""
    hot = {
        **SMALL_SCENARIO,
        "duration_s": 4.0,
        "control_rate_hz": 100_000.0,
        "physics_substeps": 100,
    }
    job = {**SMALL_JOB, "scenarios": [hot], "particles": 10_000, "iterations": 10}
    detail = refused(post_job(server, job), "budget")
    assert "GAINTUNE_MAX_JOB_STEPS" in detail
    assert "4.000e+12" in detail  # 10,000 x 10 x 4 s x 100 kHz x 100


def test_a_job_at_the_step_budget_is_accepted_and_one_step_past_refused(
    tight: ServerProcess,
) -> None:
    answer = post_job(tight, SMALL_JOB)
    assert answer.status_code == 201, answer.text[:300]
    with httpx.Client(base_url=tight.url, timeout=QUICK) as client:
        client.post(f"/jobs/{answer.json()['id']}/cancel")
    # 0.5005 s: 500 control periods still (floor), so the same steps; 0.501 s is one more
    longer = {**SMALL_JOB, "scenarios": [{**SMALL_SCENARIO, "duration_s": 0.501}]}
    detail = refused(post_job(tight, longer), "budget")
    assert "1.303e+04" in detail and "1.300e+04" in detail  # 13 runs of 1002 and 1000 steps
    validated = {**SMALL_JOB, "validation": [{**SMALL_SCENARIO, "name": "held-out"}]}
    refused(post_job(tight, validated), "validation 1.000e+03")


# -- 6. limits that cannot be dodged ----------------------------------------------------


def test_a_fresh_token_per_request_does_not_dodge_the_rate_limit(tmp_path: Path) -> None:
    limited = start_server(tmp_path, workers=0, GAINTUNE_RATE_LIMIT_PER_MINUTE="5")
    try:
        codes = []
        for i in range(8):
            headers = {"Authorization": f"Bearer fake-{i}"}
            codes.append(httpx.get(f"{limited.url}/controllers", headers=headers).status_code)
        assert codes == [200] * 5 + [429] * 3
    finally:
        limited.stop()


@pytest.mark.parametrize("backend", ["sqlite", "postgresql"])
def test_fifty_concurrent_submissions_against_a_quota_of_ten_store_ten(
    backend: str, request: pytest.FixtureRequest, tmp_path: Path
) -> None:
    """Counted then inserted in separate transactions, 50 concurrent POSTs stored 16
    jobs (SQLite, by the issue) or 29 (PostgreSQL, measured here on the old code)."""
    db = request.getfixturevalue("postgres_url") if backend == "postgresql" else None
    quota = start_server(tmp_path, workers=0, db=db, GAINTUNE_MAX_QUEUED_JOBS="10")
    try:

        def submit(i: int) -> int:
            return post_job(quota, {**SMALL_JOB, "seed": i}, 60).status_code

        with ThreadPoolExecutor(50) as pool:
            codes = list(pool.map(submit, range(50)))
        assert codes.count(201) == 10 and codes.count(429) == 40, codes
        with httpx.Client(base_url=quota.url, timeout=QUICK) as client:
            assert client.get("/jobs", params={"state": "queued"}).json()["count"] == 10
    finally:
        quota.stop()


@pytest.mark.parametrize("backend", ["sqlite", "postgresql"])
def test_twenty_concurrent_uploads_against_a_robot_quota_of_three_store_three(
    backend: str, request: pytest.FixtureRequest, tmp_path: Path
) -> None:
    """The robot quota is counted and stored under the client's lock, as the job quota."""
    db = request.getfixturevalue("postgres_url") if backend == "postgresql" else None
    quota = start_server(tmp_path, workers=0, db=db, GAINTUNE_MAX_ROBOTS="3")
    arms = [TwoLink(m1_kg=10.0 + i).urdf().encode() for i in range(20)]
    try:

        def upload(urdf: bytes) -> int:
            with httpx.Client(base_url=quota.url, timeout=60) as client:
                return client.post("/robots", content=urdf, headers=XML).status_code

        with ThreadPoolExecutor(20) as pool:
            codes = list(pool.map(upload, arms))
        assert codes.count(201) == 3 and codes.count(429) == 17, codes
        with httpx.Client(base_url=quota.url, timeout=QUICK) as client:
            assert len(client.get("/robots").json()) == 3
    finally:
        quota.stop()


@pytest.mark.parametrize("token", [None, "s3cret"])
def test_a_quota_is_the_tokens_once_checked_else_the_addresss(
    token: str | None, tmp_path: Path
) -> None:
    """A robot quota of 1, two addresses: with the service's token they are one client
    (the second upload is over the quota), without one they are two."""
    env = {"GAINTUNE_API_TOKEN": token} if token else {}
    quota = start_server(tmp_path, workers=0, GAINTUNE_MAX_ROBOTS="1", **env)
    headers = {**XML, **({"Authorization": f"Bearer {token}"} if token else {})}
    try:
        codes = []
        for i, address in enumerate(("127.0.0.1", "127.0.0.2")):
            transport = httpx.HTTPTransport(local_address=address)
            with httpx.Client(base_url=quota.url, timeout=QUICK, transport=transport) as client:
                urdf = TwoLink(m1_kg=40.0 + i).urdf().encode()
                codes.append(client.post("/robots", content=urdf, headers=headers).status_code)
        assert codes == ([201, 429] if token else [201, 201])
    finally:
        quota.stop()


def test_robots_have_a_quota_and_can_be_deleted_unless_a_job_uses_them(
    tight: ServerProcess,
) -> None:
    arms = [TwoLink(m1_kg=1.0 + i).urdf().encode() for i in range(3)]
    with httpx.Client(base_url=tight.url, timeout=QUICK) as client:
        first, second = (client.post("/robots", content=a, headers=XML) for a in arms[:2])
        assert first.status_code == second.status_code == 201
        refused(client.post("/robots", content=arms[2], headers=XML), "quota", 429)
        assert client.post("/robots", content=arms[0], headers=XML).status_code == 200
        robot = first.json()["id"]
        scenario = {**SMALL_SCENARIO, "joint": "elbow", "payload": None}
        job = {**SMALL_JOB, "scenarios": [scenario], "robot": robot}
        submitted = client.post("/jobs", json=job)
        assert submitted.status_code == 201, submitted.text[:300]
        refused(client.delete(f"/robots/{robot}"), "robot_id", 409)
        client.post(f"/jobs/{submitted.json()['id']}/cancel")
        assert client.delete(f"/robots/{robot}").status_code == 204
        assert client.get(f"/robots/{robot}").status_code == 404
        assert client.delete(f"/robots/{robot}").status_code == 404
        assert client.post("/robots", content=arms[2], headers=XML).status_code == 201


# -- 5. headers -------------------------------------------------------------------------


HOSTILE_URDF = (
    TwoLink()
    .urdf()
    .replace(
        "<robot ",
        '<robot xmlns:h="http://www.w3.org/1999/xhtml" ',
        1,
    )
    .replace("</robot>", "<h:script>document.title = 'owned'</h:script></robot>")
)


def test_every_answer_has_nosniff_a_csp_and_no_framing(server: ServerProcess) -> None:
    with httpx.Client(base_url=server.url, timeout=QUICK) as client:
        robot = client.post("/robots", content=HOSTILE_URDF.encode(), headers=XML)
        assert robot.status_code in (200, 201), robot.text[:300]
        answers = [
            client.get(path)
            for path in (
                "/",
                "/ui/submit",
                "/ui/jobs/x",
                "/docs",
                "/redoc",
                "/openapi.json",
                "/jobs",
                "/no/such/page",
                f"/robots/{robot.json()['id']}/urdf",
                "/ui/static/job.js",
            )
        ]
        answers.append(client.post("/jobs", content=b"x" * 300_000))
    for answer in answers:
        where = str(answer.request.url)
        assert answer.headers["x-content-type-options"] == "nosniff", where
        policy = dict(
            d.split(" ", 1) for d in answer.headers["content-security-policy"].split("; ")
        )
        assert policy["script-src"] == "'self'", where  # no inline, eval or other origin
        assert policy["default-src"] == "'self'" and policy["object-src"] == "'none'"
        assert policy["frame-ancestors"] == "'none'", where
        assert answer.headers["x-frame-options"] == "DENY", where
        assert answer.headers["referrer-policy"] == "no-referrer", where


def test_a_urdf_download_is_an_attachment(server: ServerProcess) -> None:
    with httpx.Client(base_url=server.url, timeout=QUICK) as client:
        robot = client.post("/robots", content=HOSTILE_URDF.encode(), headers=XML).json()["id"]
        answer = client.get(f"/robots/{robot}/urdf")
    assert answer.content == HOSTILE_URDF.encode()
    assert answer.headers["content-disposition"] == f'attachment; filename="{robot}.urdf"'


def test_docs_pages_load_nothing_from_another_origin(server: ServerProcess) -> None:
    with httpx.Client(base_url=server.url, timeout=QUICK) as client:
        for page in ("/docs", "/redoc"):
            html = client.get(page).text
            assert "http" not in html.replace("http://www.w3.org", ""), html
            assert "<script>" not in html  # no inline script: every <script> has a src
            for src in [part.split('"')[0] for part in html.split('src="')[1:]]:
                assert client.get(src).status_code == 200, src
