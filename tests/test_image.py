"""The image's smoke test, in a container of the image `.ci/image` built: the same checks
as the wheel's (tests/test_wheel.py) on what the Dockerfile installed. Runs only where a
container engine runs: `.ci/image` sets GAINTUNE_IMAGE (the image's tag) and
GAINTUNE_CONTAINER_ENGINE (podman or docker); elsewhere it is skipped, and the wheel test
stands in."""

from __future__ import annotations

import json
import os
import subprocess
from collections.abc import Iterator

import httpx
import pytest

from tests.server import free_port, wait_until
from tests.test_wheel import tune_a_shipped_study

IMAGE = os.environ.get("GAINTUNE_IMAGE", "")
ENGINE = os.environ.get("GAINTUNE_CONTAINER_ENGINE", "")

pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(
        not (IMAGE and ENGINE),
        reason="no image to test: `.ci/image` builds one where podman or docker runs "
        "(tests/test_wheel.py stands in)",
    ),
]

# the names the wheel installed at site-packages' top level, from its RECORD
TOP_LEVEL = (
    "import importlib.metadata as m, json; "
    "print(json.dumps(sorted({f.parts[0] for f in m.files('gaintune') "
    "if f.parts[0] != '..' and not f.parts[0].endswith('.dist-info')})))"
)


def engine(*args: str, timeout_s: float = 120.0) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [ENGINE, *args], capture_output=True, text=True, timeout=timeout_s, check=False
    )


def in_image(*command: str) -> subprocess.CompletedProcess[str]:
    return engine("run", "--rm", IMAGE, *command)


def test_the_image_installs_one_top_level_name() -> None:
    imported = in_image("python", "-c", "import sim")
    assert imported.returncode != 0 and "No module named 'sim'" in imported.stderr
    helped = in_image("gaintune", "--help")
    assert helped.returncode == 0 and "studies" in helped.stdout, helped.stderr
    listed = in_image("python", "-c", TOP_LEVEL)
    assert listed.returncode == 0, listed.stderr
    assert json.loads(listed.stdout) == ["gaintune"]


@pytest.fixture
def container() -> Iterator[str]:
    """The image's own command (`gaintune serve`, one worker) on a loopback port."""
    port = free_port()
    started = engine("run", "--detach", "--rm", "--publish", f"127.0.0.1:{port}:8000", IMAGE)
    assert started.returncode == 0, started.stderr
    name = started.stdout.strip()
    url = f"http://127.0.0.1:{port}"
    try:

        def answers() -> bool:
            try:
                return httpx.get(f"{url}/healthz", timeout=1.0).status_code == 200
            except httpx.HTTPError:
                return False

        wait_until(answers, "the container's service to answer", timeout_s=120.0, poll_s=0.5)
        yield url
    finally:
        engine("stop", "--time", "10", name)


def test_the_image_serves_a_tuning_job(container: str) -> None:
    with httpx.Client(base_url=container, timeout=30.0) as client:
        tune_a_shipped_study(client)
