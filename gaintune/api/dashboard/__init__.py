"""The web dashboard: pages served by the same FastAPI app at `/` and `/ui/...`.

The pages are static shells; their scripts read and write through the JSON API (with
the bearer token when the service asks for one), so a page shows nothing the API would
refuse and there is one source of data. Everything works offline: the scripts and styles
ship in this package, and plotly.js comes from the `plotly` wheel.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache
from html import escape
from importlib.resources import files
from importlib.resources.abc import Traversable
from pathlib import Path
from string import Template

from fastapi import APIRouter, FastAPI
from fastapi.responses import FileResponse, HTMLResponse
from fastapi.staticfiles import StaticFiles

# this package's data (pages/, static/), found through importlib.resources as the wheel
# installs it; Starlette serves static/ from a folder on disk, which an installed package is
HERE: Traversable = files("gaintune.api.dashboard")
PAGES = HERE / "pages"
STATIC = Path(str(HERE / "static"))


def _plotly_js() -> Path:
    """The plotly wheel's bundled plotly.min.js (its Python side is never used)."""
    try:
        bundled = files("plotly") / "package_data" / "plotly.min.js"
    except ModuleNotFoundError:
        raise RuntimeError("the dashboard needs the plotly package (pip install plotly)") from None
    return Path(str(bundled))


PLOTLY_JS = _plotly_js()
# the scripts change with the package; plotly.js only with the wheel's version
NO_CACHE = {"Cache-Control": "no-cache"}
LONG_CACHE = {"Cache-Control": "public, max-age=86400"}

router = APIRouter(include_in_schema=False)


@dataclass(frozen=True)
class Page:
    title: str
    script: str  # its module in static/
    charts: bool  # loads plotly.js


PAGES_BY_NAME = {
    "jobs": Page("jobs", "jobs.js", charts=False),
    "job": Page("job", "job.js", charts=True),
    "compare": Page("compare jobs", "compare.js", charts=True),
    "submit": Page("submit a job", "submit.js", charts=False),
}


@cache
def html(name: str) -> str:
    """pages/<name>.html (its <main>) in the shared layout: head, styles, scripts, nav."""
    page = PAGES_BY_NAME[name]
    scripts = ['  <script src="/ui/vendor/plotly.min.js"></script>'] if page.charts else []
    scripts.append(f'  <script type="module" src="/ui/static/{page.script}"></script>')
    layout = Template((PAGES / "layout.html").read_text())
    return layout.substitute(
        title=escape(page.title),
        scripts="\n".join(scripts),
        main=(PAGES / f"{name}.html").read_text().rstrip("\n"),
    )


def _page(name: str) -> HTMLResponse:
    return HTMLResponse(html(name), headers=NO_CACHE)


@router.get("/")
def jobs_page() -> HTMLResponse:
    return _page("jobs")


@router.get("/ui/jobs/{job_id}")
def job_page(job_id: str) -> HTMLResponse:
    return _page("job")


@router.get("/ui/compare")
def compare_page() -> HTMLResponse:
    return _page("compare")


@router.get("/ui/submit")
def submit_page() -> HTMLResponse:
    return _page("submit")


@router.get("/ui/vendor/plotly.min.js")
def plotly_js() -> FileResponse:
    return FileResponse(PLOTLY_JS, media_type="text/javascript", headers=LONG_CACHE)


def mount(app: FastAPI) -> None:
    app.include_router(router)
    app.mount("/ui/static", StaticFiles(directory=STATIC), name="dashboard-static")
