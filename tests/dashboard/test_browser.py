"""The dashboard in a real headless Chromium against a real `gaintune serve`.

Every figure a page draws is checked against the JSON API it came from: the convergence
chart against GET /jobs/{id}/history, the response charts against GET .../responses,
the downloads byte for byte against GET .../gains.yaml and .../ros2_control.yaml.
"""

from __future__ import annotations

import math
import re
import time
from pathlib import Path
from typing import Any
from urllib.parse import unquote, urlparse

import httpx
import pytest

from tests.api.conftest import wait_for
from tests.dashboard.conftest import screenshot
from tests.server import ServerProcess, start_server

pytestmark = pytest.mark.slow

# long enough per iteration (about 0.3 s with warm kernels) for the page to see the
# convergence chart grow while the job runs
WATCHED = {"controller": "ros2_pid", "study": "examples/quick", "iterations": 10, "particles": 800}
SMALL = {"controller": "pid", "study": "examples/quick", "iterations": 3, "particles": 8, "seed": 2}

# Run by Playwright in the page at every poll until the job has ended: records the
# convergence chart's length (in `window.__drawn`) with the job's state read in the same
# go (read in two calls, the page's poll could redraw both in between)
RECORD_CHART_UNTIL_ENDED = """() => {
  const div = document.getElementById("convergence");
  const drawn = div && div.data ? div.data[0].x.length : 0;
  (window.__drawn = window.__drawn || []).push(drawn);
  const state = document.getElementById("job-state").textContent;
  return ["succeeded", "failed", "cancelled"].includes(state);
}"""

CHART_DATA = """(id) => {
  const div = document.getElementById(id);
  return div && div.data ? div.data.map((t) => ({x: t.x, y: t.y, meta: t.meta})) : null;
}"""


def finished_job(api: httpx.Client, body: dict[str, Any]) -> str:
    job_id: str = api.post("/jobs", json=body).json()["id"]
    assert wait_for(api, job_id, {"succeeded", "failed"}, 300)["state"] == "succeeded"
    return job_id


def chart(page: Any, div_id: str) -> list[dict[str, Any]]:
    data: list[dict[str, Any]] | None = page.evaluate(CHART_DATA, div_id)
    assert data is not None, f"no chart in #{div_id}"
    return data


def signal(traces: list[dict[str, Any]], job: str | None, name: str) -> dict[str, Any]:
    found = [
        t for t in traces if t["meta"]["signal"] == name and t["meta"].get("job") in (job, None)
    ]
    assert len(found) == 1, (job, name, [t["meta"] for t in traces])
    return found[0]


def same(drawn: list[Any], served: list[Any]) -> bool:
    """Equal as numbers; plotly keeps a gap (None in the JSON) as null."""
    return len(drawn) == len(served) and all(
        (a is None and b is None) or (a is not None and b is not None and a == b)
        for a, b in zip(drawn, served, strict=True)
    )


def degrees(values: list[float | None]) -> list[float | None]:
    """The API's rad as the dashboard draws them (the same double operations as its JS)."""
    return [None if v is None else v * (180 / math.pi) for v in values]


def wait_until_asked(page: Any, held: list[Any], what: str, timeout_s: float = 30.0) -> Any:
    """The first request a `page.route` handler has held (`held.append`). Route handlers
    run only while Playwright is called, so the poll pauses with the page's own wait; the
    bound (Playwright's default) is a hang guard, not a guess at the page's speed."""
    deadline = time.monotonic() + timeout_s
    while not held:
        if time.monotonic() >= deadline:
            raise AssertionError(f"the page did not ask for {what} within {timeout_s:.0f} s")
        page.wait_for_timeout(50)
    return held[0]


def field_error(page: Any, field: str) -> str:
    """The message beside a form field, once shown (an empty one is not displayed)."""
    message = page.locator(f'[data-field="{field}"] > .field-error')
    message.wait_for()
    text: str = message.text_content()
    return text


def test_a_job_submitted_through_the_form_is_watched_to_the_end_and_its_result_read(
    page: Any, server: ServerProcess, api: httpx.Client, tmp_path: Path
) -> None:
    page.goto(f"{server.url}/ui/submit")
    page.select_option("#controller", WATCHED["controller"])
    page.select_option("#study", WATCHED["study"])
    page.fill("#iterations", str(WATCHED["iterations"]))
    page.fill("#particles", str(WATCHED["particles"]))
    page.fill("#seed", "4")
    page.click("#submit-button")
    page.wait_for_url(f"{server.url}/ui/jobs/*")
    job_id = page.url.rsplit("/", 1)[-1]
    job = api.get(f"/jobs/{job_id}").json()
    assert job["request"] == {**WATCHED, "seed": 4}

    # watch the chart while the job runs: it grows, never shrinks, without a reload
    page.evaluate("window.__notReloaded = true")
    # polled every 50 ms, several times per iteration (about 0.3 s each); the bound is a
    # guard against a hang, not a speed test
    page.wait_for_function(RECORD_CHART_UNTIL_ENDED, polling=50, timeout=300_000)
    seen: list[int] = page.evaluate("window.__drawn")
    assert page.text_content("#job-state") == "succeeded", seen
    assert page.evaluate("window.__notReloaded") is True
    total = WATCHED["iterations"]
    assert seen == sorted(seen) and seen[-1] == total, seen
    assert any(0 < n < total for n in seen), f"the chart never showed a running job: {seen}"
    assert page.text_content("#progress-text") == f"{total} / {total} iterations (100 %)"

    history = api.get(f"/jobs/{job_id}/history").json()["data"]
    convergence = chart(page, "convergence")
    best = signal(convergence, None, "best_objective")
    mean = signal(convergence, None, "mean_objective")
    assert best["x"] == [h["iteration"] for h in history] == list(range(1, total + 1))
    assert best["y"] == [h["best_objective"] for h in history]
    assert mean["y"] == [h["mean_objective"] for h in history]

    # the result: gains with units, metrics, responses, robustness
    page.wait_for_selector("#responses .chart[data-scenario]")
    result = api.get(f"/jobs/{job_id}/result").json()
    for name, value in result["best_gains"].items():
        cell = page.text_content(f'#gains-table tr[data-gain="{name}"] td.num')
        assert math.isclose(float(cell), value, rel_tol=1e-5), (name, cell, value)
    assert page.text_content('#gains-table tr[data-gain="p"] td:last-child') == "Nm/rad"
    objective_row = page.locator('#metrics-table tr[data-metric="objective"] td.num')
    scenario_names = list(result["scenarios"])
    for i, name in enumerate(scenario_names):
        assert math.isclose(
            float(objective_row.nth(i).text_content()),
            result["scenarios"][name]["objective"],
            rel_tol=1e-3,
        )
    responses = api.get(f"/jobs/{job_id}/responses").json()["scenarios"]
    assert [r["name"] for r in responses] == scenario_names
    for i, response in enumerate(responses):
        traces = chart(page, f"response-{i}")
        for name, served in [
            ("reference_deg", degrees(response["trace"]["reference_rad"])),
            ("position_deg", degrees(response["trace"]["position_rad"])),
            ("torque_nm", response["trace"]["torque_nm"]),
        ]:
            drawn = signal(traces, job_id, name)
            assert drawn["x"] == response["time_s"]
            assert same(drawn["y"], served), name
    rows = page.locator("#robustness-table tbody tr")
    assert rows.count() == len(result["robustness"])
    delay = result["robustness"][scenario_names[0]]["delay_margin"]
    assert page.text_content("#robustness-table tbody tr:first-child td").startswith(
        f"{'>=' if delay['at_limit'] else ''}{delay['steps']} ("
    )

    # downloads: byte for byte what the API serves
    with page.expect_download() as saved:
        page.click("#download-gains")
    assert Path(saved.value.path()).read_bytes() == api.get(f"/jobs/{job_id}/gains.yaml").content
    assert saved.value.suggested_filename == f"gaintune-ros2_pid-{job_id[:8]}.yaml"
    page.select_option("#ros2-node", "pid_controller")
    with page.expect_download() as saved:
        page.click("#download-ros2")
    expected = api.get(f"/jobs/{job_id}/ros2_control.yaml", params={"node": "pid_controller"})
    assert Path(saved.value.path()).read_bytes() == expected.content
    screenshot(page, "job")


def test_a_job_seen_finished_shows_its_whole_history(
    page: Any, server: ServerProcess, api: httpx.Client
) -> None:
    # both workers busy, so the job is still queued when the page first reads it
    blockers = [
        api.post("/jobs", json={**SMALL, "iterations": 2000, "particles": 64}).json()["id"]
        for _ in range(2)
    ]
    for blocker in blockers:
        wait_for(api, blocker, {"running"}, 60)
    job_id = api.post("/jobs", json={**SMALL, "robustness": False}).json()["id"]
    held: list[Any] = []  # the page's first read of the job, answered once it has finished

    def the_job(url: str) -> bool:  # GET /jobs/{id} of the API, not the page /ui/jobs/{id}
        return urlparse(url).path == f"/jobs/{job_id}"

    page.route(the_job, held.append)
    page.goto(f"{server.url}/ui/jobs/{job_id}")
    first_read = wait_until_asked(page, held, "the job")
    assert api.get(f"/jobs/{job_id}").json()["state"] == "queued"
    for blocker in blockers:
        assert api.post(f"/jobs/{blocker}/cancel").status_code == 200
    assert wait_for(api, job_id, {"succeeded", "failed"}, 300)["state"] == "succeeded"
    first_read.continue_()
    page.unroute(the_job)
    page.wait_for_function("() => document.getElementById('job-state').textContent === 'succeeded'")
    # a history read beside that first answer, while the job was queued, would be empty
    history = api.get(f"/jobs/{job_id}/history").json()["data"]
    drawn = signal(chart(page, "convergence"), None, "best_objective")
    every_iteration = list(range(1, SMALL["iterations"] + 1))
    assert drawn["x"] == [h["iteration"] for h in history] == every_iteration
    # pid's law is not control_toolbox's: no ros2_control download, and the page says why
    page.wait_for_function("() => document.getElementById('download-note').textContent !== ''")
    assert page.is_disabled("#download-ros2")
    assert page.text_content("#download-note") == (
        "pid gains do not export to ros2_control (its law is not control_toolbox's PID): "
        "tune ros2_pid"
    )


def test_a_bad_budget_and_a_bad_field_are_shown_beside_them(
    page: Any, server: ServerProcess, api: httpx.Client
) -> None:
    before = api.get("/jobs").json()["count"]
    page.goto(f"{server.url}/ui/submit")
    page.wait_for_selector("#controller option", state="attached")
    page.fill("#iterations", "100000")
    page.fill("#particles", "10000")
    page.click("#submit-button")
    budget = field_error(page, "budget")
    assert budget.startswith("budget: ") and "physics steps" in budget
    assert "GAINTUNE_MAX_JOB_STEPS" in budget
    page.fill("#iterations", "0")
    page.fill("#particles", "8")
    page.click("#submit-button")
    assert "greater than or equal to 1" in field_error(page, "iterations")
    assert page.locator('[data-field="budget"] > .field-error').text_content() == ""  # gone
    assert page.get_attribute("#iterations", "aria-invalid") == "true"
    page.fill("#iterations", "2")
    page.fill("#weight-rise_time", "-1")
    page.click("#submit-button")
    assert field_error(page, "weights.rise_time").startswith("weights.rise_time:")
    assert page.url == f"{server.url}/ui/submit"
    assert api.get("/jobs").json()["count"] == before  # nothing was queued


# the better side of each margin row of the compare page, and how to read it from a result
MARGINS: dict[str, tuple[str, Any]] = {
    "delay": ("higher", lambda m: m["delay_margin"]["steps"]),
    "gain_low": ("lower", lambda m: m["gain_margin"]["low"]),
    "gain_high": ("higher", lambda m: m["gain_margin"]["high"]),
    "b0_low": ("lower", lambda m: m["inertia_mismatch"]["low"]),
    "b0_high": ("higher", lambda m: m["inertia_mismatch"]["high"]),
    "payload": ("higher", lambda m: m["payload_kg"]),
    "snr_floor": ("lower", lambda m: m["noise_floor_snr_db"]),
}


def as_shown(value: Any) -> float | None:
    """A value as the page compares it: 4 significant digits (`number()`), a margin's
    value, None (the worst) when missing."""
    if isinstance(value, dict):
        value = value["value"]
    return None if value is None else float(f"{value:.3e}")


def better(values: list[Any], side: str) -> list[int]:
    shown = [as_shown(v) for v in values]
    if all(v == shown[0] for v in shown):
        return []
    present = [v for v in shown if v is not None]
    best = max(present) if side == "higher" else min(present)
    return [i for i, v in enumerate(shown) if v == best]


def marked(page: Any, row: str, columns: int) -> list[int]:
    cells = page.locator(f'#compare-metrics tr[data-row="{row}"] td')
    assert cells.count() == columns, row
    return [i for i in range(columns) if "best" in (cells.nth(i).get_attribute("class") or "")]


def compared(page: Any, server: ServerProcess, picked: list[str]) -> list[str]:
    """Compare the jobs through the form; their ids in the columns' order."""
    page.goto(f"{server.url}/ui/compare")
    for job_id in picked:
        page.check(f'input[name="job"][value="{job_id}"]')
    page.click("#compare-button")
    page.wait_for_selector("#compare-responses .chart")
    ids = unquote(page.url.split("?ids=", 1)[1]).split(",")  # columns in the list's order
    assert sorted(ids) == sorted(picked)
    return ids


def test_two_jobs_compared_side_by_side_and_overlaid(
    page: Any, server: ServerProcess, api: httpx.Client
) -> None:
    picked = [finished_job(api, SMALL), finished_job(api, {**SMALL, "controller": "ladrc"})]
    ids = compared(page, server, picked)
    results = [api.get(f"/jobs/{i}/result").json() for i in ids]
    columns = len(ids)
    # the gains of both controllers side by side, none ranked
    names = {name for r in results for name in r["best_gains"]}
    assert "kp" in names and "wc" in names
    for name in names:
        assert marked(page, f"gain/{name}", columns) == []
        cells = page.locator(f'#compare-metrics tr[data-row="gain/{name}"] td')
        for i, result in enumerate(results):
            text = cells.nth(i).text_content()
            if name in result["best_gains"]:
                value = float(text.split()[0])
                assert math.isclose(value, result["best_gains"][name], rel_tol=1e-5), name
            else:
                assert text == "—", (name, text)
    # the metrics, lower is better, marked only where the jobs differ
    for scenario in results[0]["scenarios"]:
        for metric in ("rise_time_s", "overshoot_pct", "max_steady_error_deg", "objective"):
            values = [r["scenarios"][scenario][metric] for r in results]
            assert marked(page, f"{scenario}/{metric}", columns) == better(values, "lower")
    # the margins, each with its better side
    for scenario in results[0]["robustness"]:
        for key, (side, pick) in MARGINS.items():
            values = [pick(r["robustness"][scenario]) for r in results]
            assert marked(page, f"margin/{scenario}/{key}", columns) == better(values, side), (
                scenario,
                key,
                values,
            )
    assert page.locator("#compare-metrics td.best").count() > 0
    responses = [api.get(f"/jobs/{i}/responses").json()["scenarios"] for i in ids]
    for i, scenario in enumerate(responses[0]):
        traces = chart(page, f"compare-response-{i}")
        assert page.get_attribute(f"#compare-response-{i}", "data-scenario") == scenario["name"]
        for name, axis in axes(page, f"compare-response-{i}").items():
            assert UNIT.search(axis["title"]) and "rad" not in axis["title"], (name, axis)
        for job_id, served in zip(ids, responses, strict=True):
            drawn = signal(traces, job_id, "position_deg")
            assert same(drawn["y"], degrees(served[i]["trace"]["position_rad"]))
    screenshot(page, "compare")


def test_two_equal_jobs_compared_mark_nothing(
    page: Any, server: ServerProcess, api: httpx.Client
) -> None:
    # the same request twice: the same gains, metrics and margins, every row a tie
    twins = [finished_job(api, SMALL), finished_job(api, SMALL)]
    ids = compared(page, server, twins)
    first, second = (api.get(f"/jobs/{i}/result").json() for i in ids)
    assert first["best_gains"] == second["best_gains"]
    assert first["robustness"] and first["scenarios"] == second["scenarios"]
    rows = page.locator("#compare-metrics tr[data-row]")
    keys = [rows.nth(i).get_attribute("data-row") for i in range(rows.count())]
    assert any(k.startswith("gain/") for k in keys) and any(k.startswith("margin/") for k in keys)
    assert page.locator("#compare-metrics td.best").count() == 0
    assert "★" not in page.text_content("#compare-metrics")


def test_the_jobs_table_refreshes_by_itself_filters_and_cancels(
    page: Any, server: ServerProcess, api: httpx.Client
) -> None:
    page.goto(f"{server.url}/")
    page.wait_for_selector("#jobs-body tr")
    page.evaluate("window.__notReloaded = true")
    long = {**SMALL, "iterations": 2000, "particles": 64}
    job_id = api.post("/jobs", json=long).json()["id"]
    row = page.locator(f'#jobs-body tr[data-job-id="{job_id}"]')
    row.wait_for()  # appeared without a reload
    page.wait_for_function(
        f"() => document.querySelector('tr[data-job-id=\"{job_id}\"] progress')?.value > 0",
        timeout=120_000,
    )
    assert row.locator("td").nth(5).text_content() == "64 × 2000"
    screenshot(page, "jobs")
    row.locator("button.cancel").click()
    page.wait_for_selector(f'tr[data-job-id="{job_id}"][data-state="cancelled"]', timeout=60_000)
    assert api.get(f"/jobs/{job_id}").json()["state"] == "cancelled"
    page.select_option("#state-filter", "cancelled")
    page.wait_for_function(
        "() => [...document.querySelectorAll('#jobs-body tr[data-state]')]"
        ".every((r) => r.dataset.state === 'cancelled')"
    )
    assert page.locator(f'tr[data-job-id="{job_id}"]').count() == 1
    assert page.evaluate("window.__notReloaded") is True


def test_an_nsga2_front_point_clicked_shows_its_gains(
    page: Any, server: ServerProcess, api: httpx.Client
) -> None:
    job_id = finished_job(
        api, {**SMALL, "optimizer": "nsga2", "particles": 12, "robustness": False}
    )
    front = api.get(f"/jobs/{job_id}/result").json()["pareto_front"]
    assert front
    held: list[Any] = []  # the responses, simulated on request, arrive when released
    page.route("**/responses", held.append)
    page.goto(f"{server.url}/ui/jobs/{job_id}")
    page.wait_for_selector("#pareto .scatterlayer .point")
    drawn = signal(chart(page, "pareto"), None, "pareto_front")
    for name, axis in axes(page, "pareto").items():
        assert UNIT.search(axis["title"]), (name, axis["title"])
    assert drawn["x"] == [p["rise_time_s"] for p in front]
    assert drawn["y"] == [p["overshoot_pct"] for p in front]
    point = page.locator("#pareto .scatterlayer .point").nth(0)
    point.scroll_into_view_if_needed()
    box = point.bounding_box()
    centre = (box["x"] + box["width"] / 2, box["y"] + box["height"] / 2)
    # the user aims, then the responses arrive: the front must not move under the pointer
    # (it did, with the responses above it; CI once clicked a response chart instead)
    wait_until_asked(page, held, "the responses").continue_()
    page.wait_for_selector("#response-0 .main-svg")
    page.mouse.move(*centre)  # plotly picks the point under the pointer on hover
    page.mouse.click(*centre)
    page.wait_for_selector("#pareto-gains")
    heading = page.text_content("#pareto-selection h3")
    index = int(heading.split()[1]) - 1
    for name, value in front[index]["gains"].items():
        cell = page.text_content(f'#pareto-gains tr[data-gain="{name}"] td.num')
        assert math.isclose(float(cell), value, rel_tol=1e-5), name


def test_with_a_token_the_pages_ask_once_and_show_nothing_before(
    browser: Any, tmp_path: Path
) -> None:
    guarded = start_server(
        tmp_path / "guarded", workers=1, GAINTUNE_API_TOKEN="s3cret", GAINTUNE_PROTECT_READS="1"
    )
    try:
        with guarded.client("s3cret") as api:
            job_id = finished_job(api, {**SMALL, "robustness": False})
        context = browser.new_context()
        page = context.new_page()
        page.goto(f"{guarded.url}/")
        page.wait_for_selector("#token-dialog[open]")
        assert page.locator("#jobs-body tr").count() == 0  # nothing shown without it
        page.fill("#token-dialog input[name=token]", "wrong")
        page.click("#token-dialog button[type=submit]")
        page.wait_for_selector("#token-dialog[open] .token-refused:not([hidden])")
        assert page.locator("#jobs-body tr").count() == 0
        page.fill("#token-dialog input[name=token]", "s3cret")
        page.click("#token-dialog button[type=submit]")
        page.wait_for_selector(f'tr[data-job-id="{job_id}"]')
        # the other pages of the tab reuse it: the form submits without a second prompt
        page.goto(f"{guarded.url}/ui/submit")
        page.wait_for_selector("#controller option", state="attached")
        page.fill("#iterations", "2")
        page.fill("#particles", "4")
        page.click("#submit-button")
        page.wait_for_url(f"{guarded.url}/ui/jobs/*")
        assert page.locator("#token-dialog[open]").count() == 0
        new_id = page.url.rsplit("/", 1)[-1]
        with guarded.client("s3cret") as api:
            assert api.get(f"/jobs/{new_id}").json()["request"]["iterations"] == 2
        context.close()
    finally:
        guarded.stop()


# every axis of a chart div: its title, type, the range plotly settled on (log10 units on
# a log axis) and, for y axes, what it overlays
AXES = """(id) => {
  const full = document.getElementById(id)._fullLayout;
  return Object.fromEntries(Object.keys(full).filter((k) => /^[xy]axis\\d*$/.test(k)).map((k) =>
    [k, {title: full[k].title.text, type: full[k].type, range: full[k].range,
         overlaying: full[k].overlaying || null, side: full[k].side}]));
}"""
TRACE_AXES = """(id) => document.getElementById(id)._fullData.map((t) =>
  ({signal: t.meta.signal, yaxis: t.yaxis, name: t.name}))"""
UNIT = re.compile(r"\((s|deg|Nm|%|count|dimensionless)[,)]")


def axes(page: Any, div_id: str) -> dict[str, dict[str, Any]]:
    found: dict[str, dict[str, Any]] = page.evaluate(AXES, div_id)
    return found


def within(values: list[float], axis: dict[str, Any]) -> bool:
    low, high = axis["range"]
    if axis["type"] == "log":
        values = [math.log10(v) for v in values]
    return low <= min(values) and max(values) <= high


def test_the_job_page_draws_best_and_mean_apart_in_degrees_with_error_and_limits(
    page: Any, server: ServerProcess, api: httpx.Client
) -> None:
    job_id = finished_job(api, {**SMALL, "particles": 24, "robustness": False})
    page.goto(f"{server.url}/ui/jobs/{job_id}")
    page.wait_for_selector("#responses .chart[data-scenario] .main-svg")
    history = api.get(f"/jobs/{job_id}/history").json()["data"]
    best = [h["best_objective"] for h in history]
    mean = [h["mean_objective"] for h in history]

    # best-so-far alone on the left log axis, the mean on its own log axis at the right
    convergence = axes(page, "convergence")
    on = {t["signal"]: t["yaxis"] for t in page.evaluate(TRACE_AXES, "convergence")}
    assert on == {"best_objective": "y", "mean_objective": "y2"}
    assert convergence["yaxis"]["type"] == convergence["yaxis2"]["type"] == "log"
    assert convergence["yaxis2"]["overlaying"] == "y" and convergence["yaxis2"]["side"] == "right"
    assert within(best, convergence["yaxis"]) and within(mean, convergence["yaxis2"])
    # the left axis is fitted to the best values only (plotly pads a log range, by a
    # decade each way when the best stays put): the mean reaches far above it, so on one
    # axis it would have stretched it and flattened the best
    low, high = convergence["yaxis"]["range"]
    assert low >= math.log10(min(best)) - 1.01 and high <= math.log10(max(best)) + 1.01
    assert max(mean) > 10**high, (convergence["yaxis"]["range"], mean)

    responses = api.get(f"/jobs/{job_id}/responses").json()["scenarios"]
    for i, response in enumerate(responses):
        div = f"response-{i}"
        trace = response["trace"]
        drawn = chart(page, div)
        panels = axes(page, div)
        on = {t["signal"]: t["yaxis"] for t in page.evaluate(TRACE_AXES, div)}
        assert on == {
            "reference_deg": "y",
            "position_deg": "y",
            "abs_error_deg": "y2",
            "torque_nm": "y3",
            "torque_limit_nm": "y3",
        }
        # degrees, the unit in every axis title, rad nowhere
        for name, axis in [*panels.items(), *convergence.items()]:
            assert UNIT.search(axis["title"]), (name, axis["title"])
            assert "rad" not in axis["title"], (name, axis["title"])
        assert panels["yaxis"]["title"] == "angle (deg)"
        position = degrees(trace["position_rad"])
        assert same(signal(drawn, job_id, "position_deg")["y"], position)

        # the error's magnitude in its own (log) panel: the step's transient and the
        # settled error, far below 1 % of the step, are both inside the drawn range
        error = [
            abs(r - q) * (180 / math.pi)
            for r, q in zip(trace["reference_rad"], trace["position_rad"], strict=True)
        ]
        assert same(signal(drawn, job_id, "abs_error_deg")["y"], error)
        assert panels["yaxis2"]["type"] == "log"
        settled = [e for e in error[-len(error) // 10 :] if e > 0]
        assert settled and max(settled) < 0.01 * max(error), (max(settled), max(error))
        assert within([min(settled), max(error)], panels["yaxis2"])

        # the limit of the torque command, both signs, as the API says the run had it
        limit = trace["torque_limit_nm"]
        lines = signal(drawn, job_id, "torque_limit_nm")
        assert lines["y"] == [limit, limit, None, -limit, -limit]
        assert lines["x"][0] == response["time_s"][0] and lines["x"][1] == response["time_s"][-1]
        assert within([-limit, limit], panels["yaxis3"])
        assert panels["yaxis3"]["title"] == "torque (Nm)"
    screenshot(page, "job-panels")


PLACEHOLDERS = """() => Object.fromEntries([...document.querySelectorAll("#submit-form input")]
  .map((input) => [input.name, input.placeholder]))"""


def test_the_submit_form_shows_the_chosen_studys_values(
    page: Any, server: ServerProcess, api: httpx.Client
) -> None:
    catalogue = api.get("/scenarios").json()
    settings = catalogue["study_settings"]
    quick = settings["examples/quick"]
    budget = ("iterations", "particles", "seed")
    # another study whose budget, seed and weights all differ from the first one's
    other = next(
        name
        for name, s in settings.items()
        if all(s[k] != quick[k] for k in budget) and s["weights"] != quick["weights"]
    )

    def expected(study: dict[str, Any]) -> dict[str, str]:
        per_joint = "" if study["strategy"] == "shared" else " per joint"
        shown = {"iterations": f"{study['iterations']}{per_joint}"}
        shown |= {k: str(study[k]) for k in ("particles", "seed")}
        # as JS prints a number: 1.0 is "1"
        weights = {f"weights.{k}": f"{v:g}" for k, v in study["weights"].items()}
        return shown | weights

    page.goto(f"{server.url}/ui/submit")
    page.wait_for_function("() => document.getElementById('study-settings').textContent !== ''")
    assert page.input_value("#study") == "examples/quick"
    assert page.evaluate(PLACEHOLDERS) == expected(quick)
    assert page.text_content('#optimizer option[value=""]') == f"the study's ({quick['optimizer']})"
    assert page.text_content("#study-settings").startswith(
        f"{quick['optimizer']}, {quick['particles']} particles × {quick['iterations']} iterations"
    )

    page.select_option("#study", other)
    page.wait_for_function(
        "(n) => document.getElementById('particles').placeholder === n",
        arg=str(settings[other]["particles"]),
    )
    assert page.evaluate(PLACEHOLDERS) == expected(settings[other])
    assert page.text_content('#optimizer option[value=""]') == (
        f"the study's ({settings[other]['optimizer']})"
    )
    # and back: nothing of the other study is left over
    page.select_option("#study", "examples/quick")
    assert page.evaluate(PLACEHOLDERS) == expected(quick)
