"""Every operation of the API, fuzzed from its own OpenAPI schema against a real server.

schemathesis generates valid and invalid requests (bodies, path and query parameters:
huge and negative integers, NaN, odd unicode, wrong types, missing fields) for every
operation; none may answer 5xx, and every 4xx must say what was wrong in `detail`, naming
the field where the API validates one. Deterministic (derandomized Hypothesis) and
bounded in examples; the server runs without workers, so submitted jobs stay queued.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
import schemathesis
from hypothesis import HealthCheck, given, settings
from hypothesis.errors import Unsatisfiable
from schemathesis import GenerationMode

from api.launch import ServerProcess, start_server

EXAMPLES_PER_OPERATION = 150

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


def test_the_fuzzed_server_logged_no_traceback(served: ServerProcess, api_schema: Any) -> None:
    log = Path(served.log_path).read_text(errors="replace")
    assert "Traceback" not in log, log[-3000:]
