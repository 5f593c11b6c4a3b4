"""The pages under the Content-Security-Policy, offline, in Chromium: /docs and /redoc
render from the package's files, the dashboard's pages run with no inline script, a
URDF download never renders, and user text in a chart is text, not a link."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import pytest

from tests.robots.two_link import TwoLink
from tests.server import ServerProcess, start_server

HOSTILE_URDF = (
    TwoLink()
    .urdf()
    .replace("<robot ", '<robot xmlns:h="http://www.w3.org/1999/xhtml" ', 1)
    .replace("</robot>", "<h:script>document.title = 'owned'</h:script></robot>")
)


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[ServerProcess]:
    process = start_server(tmp_path_factory.mktemp("security"), workers=0)
    yield process
    process.stop()


@pytest.fixture
def offline(page: Any, server: ServerProcess) -> Iterator[Any]:
    """The page with every request to another origin aborted and recorded, and every
    CSP violation the browser reports recorded."""
    page.foreign = []
    page.violations = []

    def route(request_route: Any) -> None:
        if request_route.request.url.startswith(server.url):
            request_route.continue_()
        else:
            page.foreign.append(request_route.request.url)
            request_route.abort()

    page.route("**/*", route)
    page.on(
        "console",
        lambda m: page.violations.append(m.text) if "Content Security Policy" in m.text else None,
    )
    yield page
    assert not page.foreign, f"requests to other origins: {page.foreign}"
    assert not page.violations, f"CSP violations: {page.violations}"


def test_swagger_ui_renders_offline_from_the_package(offline: Any, server: ServerProcess) -> None:
    offline.goto(f"{server.url}/docs")
    offline.wait_for_selector(".opblock", timeout=20_000)
    operations = offline.locator(".opblock").count()
    assert operations >= 10  # every route: jobs, robots, catalogue, health
    assert "gaintune" in offline.locator(".info .title").first.text_content()


def test_redoc_renders_offline_from_the_package(offline: Any, server: ServerProcess) -> None:
    offline.goto(f"{server.url}/redoc")
    offline.wait_for_selector("h1", timeout=20_000)
    assert "gaintune" in offline.locator("h1").first.text_content()
    assert offline.locator("[data-section-id]").count() >= 10
    # the one thing ReDoc fetches from elsewhere, the logo of its "API docs by Redocly"
    # link, is an image that the policy blocks (no script): expected, and nothing else
    logo = [v for v in offline.violations if "img-src" in v and "cdn.redoc.ly" in v]
    assert len(logo) == len(offline.violations)
    offline.violations.clear()


@pytest.mark.parametrize("path", ["/", "/ui/submit", "/ui/compare"])
def test_the_dashboard_pages_run_under_the_policy(
    offline: Any, server: ServerProcess, path: str
) -> None:
    offline.goto(f"{server.url}{path}")
    offline.wait_for_load_state("networkidle")
    if path == "/ui/submit":  # its script ran: the form was built from the API
        offline.wait_for_selector("#controller option", state="attached")


def test_an_inline_script_is_refused_on_the_services_origin(
    offline: Any, server: ServerProcess
) -> None:
    """The policy itself, as Chromium applies it: a script injected inline does not run."""
    offline.goto(f"{server.url}/")
    offline.evaluate(
        """() => { const s = document.createElement('script');
                   s.textContent = 'window.injected = true'; document.head.append(s); }"""
    )
    assert offline.evaluate("() => window.injected === undefined")
    assert any("inline script" in v for v in offline.violations)
    offline.violations.clear()  # the one expected


def test_a_urdf_with_an_xhtml_script_downloads_and_never_runs(
    offline: Any, server: ServerProcess
) -> None:
    """Served as XML, the URDF's <h:script> ran on the service's origin (stored XSS)."""
    import httpx

    uploaded = httpx.post(
        f"{server.url}/robots",
        content=HOSTILE_URDF.encode(),
        headers={"Content-Type": "application/xml"},
    )
    robot = uploaded.json()["id"]
    offline.goto(f"{server.url}/")
    with offline.expect_download() as download:
        offline.evaluate(f"() => {{ window.location.href = '/robots/{robot}/urdf'; }}")
    assert download.value.suggested_filename == f"{robot}.urdf"
    assert offline.title() != "owned"


def test_user_text_in_a_chart_title_is_text_not_a_link(offline: Any, server: ServerProcess) -> None:
    """Plotly reads titles and legends as pseudo-HTML: a scenario named with an <a href>
    drew a live link."""
    offline.goto(f"{server.url}/ui/compare")
    offline.wait_for_function("() => window.Plotly !== undefined")
    title = '<a href="https://evil.example/">click</a> & <b>bold</b>'
    offline.evaluate(
        """async (title) => {
            const { responseChart } = await import('/ui/static/charts.js');
            const div = document.createElement('div');
            div.id = 'hostile-chart';
            document.body.append(div);
            const trace = { reference_rad: [0, 1], position_rad: [0, 1], torque_nm: [0, 1] };
            const response = { name: title, role: 'training', mode: 'joint', robot: 'ur5',
                               joint: '<a href="https://evil.example/">j</a>', time_s: [0, 1],
                               trace, joints: null };
            responseChart(div, [{ job: 'j', label: title, response }], title);
        }""",
        title,
    )
    chart = offline.locator("#hostile-chart")
    chart.locator(".gtitle").wait_for()
    assert chart.locator("a").count() == 0  # no link anywhere in the chart
    assert chart.locator(".gtitle").text_content() == title
