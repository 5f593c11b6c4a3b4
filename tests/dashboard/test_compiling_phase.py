"""A job whose worker compiles a kernel says so on the dashboard instead of "0 %".

The API's answers for the job are rewritten in the browser (Playwright's `page.route`)
to what `GET /jobs/{id}` serves while the worker compiles (`tests/test_compiling.py`
checks that the worker stores that phase): a cold kernel cache cannot be arranged for
one job of a shared server, and this is the page's part of the contract.
"""

from __future__ import annotations

import json
from typing import Any
from urllib.parse import urlparse

import httpx

from tests.server import ServerProcess

PHASE = "compiling the pid joint kernel (first run of this code on this machine, about 15 s)..."
SMALL = {"controller": "pid", "study": "examples/quick", "iterations": 1, "particles": 8}


def test_a_compiling_job_shows_its_phase_on_its_page_and_in_the_jobs_table(
    page: Any, server: ServerProcess, api: httpx.Client
) -> None:
    job_id = api.post("/jobs", json=SMALL).json()["id"]

    def served_by_the_api(url: str) -> bool:
        return urlparse(url).path in (f"/jobs/{job_id}", "/jobs")

    def compiling(route: Any) -> None:
        response = route.fetch()
        body = response.json()
        for job in body.get("data", [body]):
            if job["id"] == job_id:
                total = job["progress"]["total"]
                job.update(state="running", phase=PHASE, progress={"iteration": 0, "total": total})
        route.fulfill(response=response, json=body)

    page.route(served_by_the_api, compiling)
    page.goto(f"{server.url}/ui/jobs/{job_id}")
    shown = "document.getElementById('progress-text').textContent"
    page.wait_for_function(f"() => {shown}.startsWith({json.dumps(PHASE)})")
    page.goto(f"{server.url}/")
    cell = page.locator(f"tr[data-job-id='{job_id}'] .pct")
    cell.wait_for()
    assert cell.text_content() == "compiling"
    assert cell.get_attribute("title") == PHASE
