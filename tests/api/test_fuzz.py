"""Every operation of the API, fuzzed from its own OpenAPI schema against a real server.

schemathesis generates valid and invalid requests (bodies, path and query parameters:
huge and negative integers, NaN, odd unicode, wrong types, missing fields) for every
operation; none may answer 5xx, and every 4xx must say what was wrong in `detail`, naming
the field where the API validates one. Deterministic (derandomized Hypothesis) and
bounded in examples; the server runs without workers, so submitted jobs stay queued.
"""

from __future__ import annotations

import json
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import pytest
import schemathesis
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.errors import Unsatisfiable
from schemathesis import GenerationMode

from tests.server import ServerProcess, start_server

# the same cases every run (derandomized): 100 per operation and generation mode; at 150
# this was the suite's slowest test (44 s, most of it Hypothesis generating in-process)
EXAMPLES_PER_OPERATION = 100

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def served(tmp_path_factory: pytest.TempPathFactory) -> Iterator[ServerProcess]:
    # limits far above what the fuzzer sends: a 429 would hide what lies behind it
    server = start_server(
        tmp_path_factory.mktemp("fuzz"),
        workers=0,
        GAINTUNE_RATE_LIMIT_PER_MINUTE="1000000",
        GAINTUNE_MAX_QUEUED_JOBS="1000000",
    )
    yield server
    server.stop()


@pytest.fixture(scope="module")
def api_schema(served: ServerProcess) -> Any:
    return schemathesis.openapi.from_url(f"{served.url}/openapi.json")


def refusal_problem(case: Any, response: Any) -> str | None:
    """What is wrong with the answer to one generated request, or None."""
    if response.status_code == 429:
        return "429: the fuzzer ran into a limit, so it tested nothing behind it"
    if response.status_code >= 500:
        return f"{response.status_code}: {response.text[:300]}"
    if 400 <= response.status_code < 500:
        detail = response.json().get("detail")
        if not detail:
            return f"{response.status_code} without a detail"
        unnamed = isinstance(detail, list) and not all(item.get("field") for item in detail)
        if response.status_code == 422 and unnamed:
            return f"422 naming no field: {detail}"
    return None


def fuzz(operation: Any, mode: GenerationMode, problems: list[str]) -> int:
    """Send one operation's generated requests; returns how many were sent."""
    sent = 0

    @settings(
        max_examples=EXAMPLES_PER_OPERATION,
        derandomize=True,
        deadline=None,
        database=None,
        suppress_health_check=list(HealthCheck),
    )
    @given(case=operation.as_strategy(generation_mode=mode))
    def check(case: Any) -> None:
        nonlocal sent
        sent += 1
        response = case.call(timeout=30)
        problem = refusal_problem(case, response)
        if problem:
            problems.append(f"{case.as_curl_command()}\n    -> {problem}")

    try:
        check()
    except Unsatisfiable:  # no invalid request exists (an operation without inputs)
        assert mode is GenerationMode.NEGATIVE, operation.label
    return sent


def test_no_request_gets_a_server_error_and_every_refusal_says_why(api_schema: Any) -> None:
    """(schemathesis' own pytest loader does not run on pytest 9: its strategies are
    driven by Hypothesis directly, every operation in both generation modes.)"""
    problems: list[str] = []
    operations = [result.ok() for result in api_schema.get_all_operations()]
    assert len(operations) >= 8  # every route is fuzzed, not just the first
    for operation in operations:
        sent = sum(fuzz(operation, mode, problems) for mode in GenerationMode)
        assert sent > 0, operation.label
    assert not problems, "\n".join(problems[:20])


# -- hostile shapes (issue 22): what the schema-driven fuzzer does not generate ---------

FILE_KEYS = ["file", "urdf", "package_dirs", "log"]  # fields that name a file somewhere
VARIED = ["inertia_mismatch", "noise.position_snr_db", "robot", "robot.urdf", "calibration.log"]
json_leaf = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-(2**70), 2**70),
    st.floats(allow_nan=False, allow_infinity=False),
    st.text(max_size=8),
    st.just("/dev/zero"),
    st.just("../../etc/passwd"),
)
nested = st.recursive(
    json_leaf,
    lambda inner: (
        st.lists(inner, max_size=3)
        | st.dictionaries(st.sampled_from([*FILE_KEYS, "robot", "name", "x"]), inner, max_size=3)
    ),
    max_leaves=40,
)
hostile_name = st.one_of(
    st.text(min_size=195, max_size=205),
    st.text(max_size=10).map(lambda t: t + "\x00"),
    st.just("n" * 100_000),
)
hostile_vary = st.dictionaries(
    st.one_of(st.sampled_from(VARIED), st.from_regex(r"\Anoise\.f[0-9]{1,3}\Z")),
    st.lists(nested, min_size=1, max_size=3),
    max_size=70,
)
hostile_scenario = st.fixed_dictionaries(
    {"duration_s": st.just(0.3)},
    optional={
        "name": hostile_name,
        "vary": hostile_vary,
        "robot": nested,
        "payload": nested,
        "calibration": nested,
    },
)
hostile_job = st.fixed_dictionaries(
    {"controller": st.just("pid")},
    optional={
        "scenarios": st.lists(hostile_scenario, min_size=1, max_size=4),
        "validation": st.lists(hostile_scenario, max_size=2),
        "study": st.one_of(st.text(max_size=300), st.just("a/" * 125_000), hostile_name),
        "particles": st.integers(1, 10_000),
        "iterations": st.integers(1, 100_000),
    },
)


def names_a_file(value: Any) -> bool:
    """Whether a scenario field anywhere in `value` would point the server at a file."""
    if isinstance(value, dict):
        return any(
            k in FILE_KEYS or (k == "robot" and not isinstance(v, str)) or names_a_file(v)
            for k, v in value.items()
        )
    if isinstance(value, list):
        return any(names_a_file(v) for v in value)
    return False


def vary_names_a_file(scenario: dict[str, Any]) -> bool:
    for field, values in (scenario.get("vary") or {}).items():
        first = field.split(".")[0]
        if first in FILE_KEYS or field.split(".")[-1] in FILE_KEYS:
            return True
        if first == "robot" and any(not isinstance(v, str) for v in values):
            return True
        if names_a_file(values):
            return True
    return False


def test_hostile_job_shapes_are_refused_quickly_naming_a_field(served: ServerProcess) -> None:
    """Deep nesting, file fields at any depth and through vary:, matrices of up to 70
    fields, long names and NUL bytes, study names of any shape: never a 5xx or a hang,
    a 422 naming a field, and never accepted when a scenario would name a file."""
    problems: list[str] = []
    client = httpx.Client(base_url=served.url, timeout=30)

    @settings(
        max_examples=300,
        derandomize=True,
        deadline=None,
        database=None,
        suppress_health_check=list(HealthCheck),
    )
    @given(job=hostile_job)
    def check(job: dict[str, Any]) -> None:
        start = time.monotonic()
        answer = client.post("/jobs", json=job)
        took_s = time.monotonic() - start
        entries = [*job.get("scenarios", []), *job.get("validation", [])]
        file_named = any(
            names_a_file({k: v for k, v in e.items() if k != "vary"}) or vary_names_a_file(e)
            for e in entries
        )
        shown = json.dumps(job)[:300]
        if answer.status_code >= 500 or took_s > 5.0:
            problems.append(f"{shown} -> {answer.status_code} in {took_s:.1f} s")
        elif file_named and answer.status_code < 400:
            problems.append(f"{shown} -> {answer.status_code}: a file-naming scenario accepted")
        elif answer.status_code >= 400:
            problem = refusal_problem(None, answer)
            if problem:
                problems.append(f"{shown} -> {problem}")

    with client:
        check()
    assert not problems, "\n".join(problems[:20])


def test_the_fuzzed_server_logged_no_traceback(served: ServerProcess, api_schema: Any) -> None:
    log = Path(served.log_path).read_text(errors="replace")
    assert "Traceback" not in log, log[-3000:]
