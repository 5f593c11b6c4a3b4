"""Installed = tested: the wheel, installed into a fresh environment outside the checkout,
serves a job from the studies it ships, and claims no top-level name but `gaintune`.

The image installs this same wheel (Dockerfile: a build stage, then `pip install` of the
wheel); where a container engine runs, `.ci/image` builds it and tests/test_image.py runs
this smoke test in it; where none runs (the CI machine), this test stands in.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import sysconfig
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import httpx
import pytest
import yaml

from tests.conftest import ROOT
from tests.server import free_port, launch, wait_until

pytestmark = pytest.mark.slow

# a `gaintune` package in the folder the service starts from: a worker that imported
# the working folder's code (`python -m` puts it first on the path) would die on it
PIP = [sys.executable, "-m", "pip"]  # this environment's pip, for the wheel and the fresh one
DECOY = 'raise ImportError("the decoy gaintune in the working folder was imported")\n'


@dataclass(frozen=True)
class Installed:
    venv: Path
    site_packages: Path
    added: set[str]  # what installing the wheel put at site-packages' top level
    workdir: Path  # outside the checkout, with the decoy package

    def run(self, *args: str) -> subprocess.CompletedProcess[str]:
        return subprocess.run(
            [str(self.venv / "bin" / args[0]), *args[1:]],
            cwd=self.workdir,
            capture_output=True,
            text=True,
            timeout=300,
            env=clean_environment(),
        )


def clean_environment() -> dict[str, str]:
    """This process's environment without what would point at the checkout."""
    return {k: v for k, v in os.environ.items() if k not in {"PYTHONPATH", "VIRTUAL_ENV"}}


def source_copy(folder: Path) -> Path:
    """What the wheel is built from, copied: setuptools writes its build/ folder beside the
    sources, and a stale one in the checkout would put removed modules into the wheel."""
    ignored = shutil.ignore_patterns("__pycache__", "*.pyc", "*.egg-info", "build", "dist")
    shutil.copytree(ROOT / "gaintune", folder / "gaintune", ignore=ignored)
    for name in ("pyproject.toml", "README.md"):
        shutil.copy(ROOT / name, folder / name)
    return folder


def dependencies_path_file() -> str:
    """This environment's packages for the fresh one: installing them anew would take
    minutes. A path entry, then the import lines of this environment's own .pth files
    (pinocchio's cmeel prefix is one), but for the editable `gaintune`'s: the wheel's is
    the only `gaintune` the fresh environment may see."""
    ours = Path(sysconfig.get_paths()["purelib"])
    lines = [str(ours)]
    for path_file in sorted(ours.glob("*.pth")):
        if not path_file.name.startswith("__editable__"):
            lines += [
                line for line in path_file.read_text().splitlines() if line.startswith("import")
            ]
    return "\n".join(lines) + "\n"


@pytest.fixture(scope="module")
def installed(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Installed]:
    work = tmp_path_factory.mktemp("installed")
    dist = work / "dist"
    source = source_copy(work / "source")
    options = ["--no-deps", "--no-build-isolation", "-w", str(dist), str(source)]
    built = subprocess.run(
        [*PIP, "wheel", *options], check=True, capture_output=True, text=True, timeout=300
    )
    # no warning from the build backend (setuptools' deprecation banners among them); the
    # lines of pip's own about this machine's package index locations are not the build's
    said = [line for line in (built.stdout + built.stderr).splitlines() if "arning" in line]
    assert not [line for line in said if "Location 'file:" not in line], said
    (wheel,) = dist.glob("gaintune-*.whl")
    venv = work / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True)
    purelib = sysconfig.get_paths(vars={"base": str(venv), "platbase": str(venv)})["purelib"]
    site_packages = Path(purelib)
    before = set(os.listdir(site_packages))
    (site_packages / "dependencies.pth").write_text(dependencies_path_file())
    subprocess.run(
        [
            *PIP,
            "--python",
            str(venv / "bin" / "python"),
            "install",
            "--quiet",
            "--no-deps",
            str(wheel),
        ],
        check=True,
        capture_output=True,
        timeout=300,
    )
    added = set(os.listdir(site_packages)) - before - {"dependencies.pth"}
    workdir = work / "elsewhere"
    (workdir / "gaintune").mkdir(parents=True)
    (workdir / "gaintune" / "__init__.py").write_text(DECOY)
    yield Installed(venv, site_packages, added, workdir)


def test_the_wheel_adds_one_top_level_name(installed: Installed) -> None:
    packages = {name for name in installed.added if not name.endswith(".dist-info")}
    assert packages == {"gaintune"}, installed.added
    assert (installed.site_packages / "gaintune" / "studies" / "examples" / "quick.yaml").is_file()
    assert (installed.site_packages / "gaintune" / "api" / "migrations" / "env.py").is_file()
    imported = installed.run("python", "-c", "import sim")
    assert imported.returncode != 0 and "No module named 'sim'" in imported.stderr


def test_the_installed_command_line_lists_the_shipped_studies(installed: Installed) -> None:
    helped = installed.run("gaintune", "--help")
    assert helped.returncode == 0 and "studies" in helped.stdout, helped.stderr
    listed = installed.run("gaintune", "studies")
    assert listed.returncode == 0, listed.stderr
    assert {"examples/quick", "paper/nominal"} <= set(listed.stdout.split())


def test_the_installed_service_tunes_a_shipped_study(installed: Installed, tmp_path: Path) -> None:
    port, data = free_port(), tmp_path / "data"
    command = [str(installed.venv / "bin" / "gaintune"), "serve", "--port", str(port)]
    command += ["--workers", "1", "--data-dir", str(data)]
    environment = {**clean_environment(), "GAINTUNE_POLL_SECONDS": "0.1"}
    serving = launch(command, data, port, cwd=installed.workdir, env=environment)
    log = serving.log_path

    def decoy() -> bool:
        return "decoy" in log.read_text()

    def explain() -> str:
        return ("a worker ran the working folder's code\n" if decoy() else "") + serving.log_tail()

    try:
        with serving.client() as client:
            # a worker that imported the decoy dies at once: say so, not a timeout
            tune_a_shipped_study(client, stop_if=decoy, explain=explain)
        assert not decoy(), explain()
    finally:
        serving.stop()


def tune_a_shipped_study(
    client: httpx.Client,
    stop_if: Callable[[], bool] = lambda: False,
    explain: Callable[[], str] = lambda: "",
) -> None:
    """The smoke test of an installed service, here and in the image (tests/test_image.py):
    it lists the shipped studies, serves the dashboard's data (from the package and the
    plotly wheel), tunes a short job of a shipped study with its one worker, and gives
    the job's best gains as YAML."""
    assert "examples/quick" in client.get("/scenarios").json()["studies"]
    assert "/ui/static/jobs.js" in client.get("/").text
    assert client.get("/ui/static/job.js").status_code == 200
    assert "plotly" in client.get("/ui/vendor/plotly.min.js").text[:2000].lower()
    request = {"controller": "pid", "study": "examples/quick", "iterations": 2}
    created = client.post("/jobs", json=request | {"particles": 4, "seed": 1})
    assert created.status_code == 201, created.text
    job_url = f"/jobs/{created.json()['id']}"
    wait_until(
        lambda: finished(client, job_url) or stop_if(),
        "the job to finish",
        timeout_s=300.0,
        poll_s=0.2,
        explain=explain,
    )
    job = client.get(job_url).json()
    assert job["state"] == "succeeded", (job.get("error"), explain())
    gains = yaml.safe_load(client.get(f"{job_url}/gains.yaml").text)
    assert gains["controller"] == "pid"
    assert set(gains["gains"]["elbow_joint"]) >= {"kp", "ki", "kd"}  # the study's joint


def finished(client: httpx.Client, job_url: str) -> bool:
    return client.get(job_url).json()["state"] in {"succeeded", "failed", "cancelled"}
