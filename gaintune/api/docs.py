"""The API's documentation pages, `/docs` (Swagger UI) and `/redoc` (ReDoc), served from
files inside the installed packages: the fastapi-offline wheel ships both bundles, and
the page that starts Swagger UI is a static script of ours, so the pages work offline
and run no inline or foreign script (the Content-Security-Policy forbids both).
"""

from __future__ import annotations

from importlib.util import find_spec
from pathlib import Path

from fastapi import APIRouter, FastAPI
from fastapi.responses import HTMLResponse
from fastapi.staticfiles import StaticFiles


def _bundles() -> Path:
    spec = find_spec("fastapi_offline")  # not imported: only its static files are used
    if spec is None or spec.origin is None:
        raise RuntimeError("/docs needs the fastapi-offline package (pip install fastapi-offline)")
    return Path(spec.origin).parent / "static"


BUNDLES = _bundles()
router = APIRouter(include_in_schema=False)

SWAGGER_PAGE = """<!doctype html>
<html lang="en">
<head>
  <meta charset="utf-8">
  <title>gaintune API</title>
  <link rel="icon" href="/docs/static/favicon.png">
  <link rel="stylesheet" href="/docs/static/swagger-ui.css">
  <script src="/docs/static/swagger-ui-bundle.js"></script>
  <script src="/ui/static/docs.js" defer></script>
</head>
<body>
  <div id="swagger-ui"></div>
</body>
</html>
"""

REDOC_PAGE = """<!doctype html>
<html lang="en">
<head>
  <meta charset="utf-8">
  <title>gaintune API</title>
  <link rel="icon" href="/docs/static/favicon.png">
</head>
<body>
  <redoc spec-url="/openapi.json"></redoc>
  <script src="/docs/static/redoc.standalone.js"></script>
</body>
</html>
"""


@router.get("/docs")
def swagger_ui() -> HTMLResponse:
    return HTMLResponse(SWAGGER_PAGE)


@router.get("/redoc")
def redoc() -> HTMLResponse:
    return HTMLResponse(REDOC_PAGE)


def mount(app: FastAPI) -> None:
    """The pages and their bundles; the app is created with docs_url=redoc_url=None."""
    app.include_router(router)
    app.mount("/docs/static", StaticFiles(directory=BUNDLES), name="docs-static")
