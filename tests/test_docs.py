"""Every command the README and the manual (docs/) show runs, or parses where it cannot
run here (issue 26 item 3).

The fenced ```bash blocks of README.md and docs/**/*.md are split into commands (a
trailing backslash continues a line, `#` starts a comment, `cd` changes the directory
of the block's later commands, `VAR=value` before a command is its environment).
Each command is checked by the program's own parser; cheap ones also run for real
there, and gaintune's tuning, looking, exporting and service commands in the slow tests
at the end (`runner_of` names the test). A command that no test runs and whose kind is
not listed in PARSED_ONLY, with the reason, fails.
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import math
import os
import re
import shlex
import shutil
import signal
import subprocess
import sys
import tempfile
import tomllib
from collections.abc import Iterator
from dataclasses import dataclass, field, replace
from pathlib import Path
from types import ModuleType
from typing import Any
from unittest import mock

import click
import numpy as np
import pytest
import typer
import yaml
from markdown.extensions.toc import slugify

from gaintune.cli import app, main
from gaintune.ident.log import read_log
from gaintune.sim.controllers import CONTROLLERS
from gaintune.sim.scenario import load_scenario
from gaintune.tuner.optimizers import OPTIMIZERS
from gaintune.tuner.study import SHIPPED_STUDIES
from tests.server import free_port, launch, migrated_app

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
PAGES = [ROOT / "README.md", *sorted(DOCS.rglob("*.md"))]
SHIPPED = SHIPPED_STUDIES.resolve()  # what `gaintune studies --copy-to` copies
BASH_BLOCK = re.compile(r"^```bash\n(.*?)^```$", re.MULTILINE | re.DOTALL)

# Every command shown is parsed. These kinds also run for real, in the slow tests at the
# end (runner_of says which runs a command): on a page's scratch folder in page order,
# each on the files the commands before it wrote, tuning on a small budget
# (test_the_pages_commands_run); against services started as the docs show them
# (test_the_service_commands_run); the README's tour and docs/identification.md's
# worked example exactly as shown (test_the_readme_tour_runs,
# test_the_identification_example_runs).
RUN_ON_A_PAGE = {"tune", "batch", "simulate", "robustness", "export", "metrics"}
RUN_ON_A_SERVICE = {"serve", "submit", "jobs", "wait", "download", "prune"}
SMALL_BUDGET = {"--iterations": "2", "--particles": "4"}  # tune, batch and submit
# the commands of those kinds that are not run, by a word of theirs, and why
NOT_RUN = {
    "--dask": "its closed loops on a Dask scheduler of other machines (scheduler.example.org)",
}
# The kinds of command that are only parsed, by program (and gaintune subcommand), and
# why they are not run here. A command shown in the docs that no test runs and whose kind
# is not listed here fails.
PARSED_ONLY: dict[tuple[str, str | None], str] = {
    ("gaintune", "tune"): "the commands NOT_RUN names; every other one runs",
    ("gaintune", "report"): "tunes the paper's four controllers on each of its cases (19 s "
    "at 2 iterations of 4 particles), once per seed: tests/test_report.py runs `gaintune "
    "report studies/paper` on 3 iterations of 6 particles; --seeds 1-4 is four times that",
    ("gaintune", "metrics"): "--bag reads a recording of the robot (ros2 bag record): "
    "tests/test_rosbag_log.py runs `metrics --bag` on a bag it writes; --csv runs in "
    "test_the_pages_commands_run",
    ("gaintune", "excite"): "docs/identification.md's variants beyond its worked example "
    "(which runs): a chirp, a rosbag2 plan, a whole arm's (tests/test_identify_arm.py runs "
    "`excite --arm` on the UR5)",
    ("gaintune", "identify"): "docs/identification.md's variants beyond its worked example "
    "(which runs), on the robot's own recordings: tests/test_identify_arm.py, "
    "tests/test_arm_round_trip.py and tests/test_identify_arm_reference.py run `identify "
    "--arm` on logs and bags they simulate",
    ("gaintune", "worker"): "runs until stopped, against a PostgreSQL server",
    ("gaintune", "warmup"): "compiles every kernel (minutes of CPU from an empty cache): "
    "`make test` runs `gaintune warmup --arm` itself, before the suite (its warmup "
    "prerequisite), and tests/test_kernel_cache.py runs it for two controllers",
    ("make", None): "make demo tunes, make test runs the whole suite, make bench the "
    "benchmarks, make docs serves: `make -n` checks each target and its prerequisites",
    ("python", None): "benchmarks run for minutes; the script's own argparse parser reads "
    "the arguments, then the script stops",
    ("dask", None): "a scheduler or worker runs until stopped; distributed's own click "
    "command parses the arguments",
    ("pip", None): "installs packages; the files it names must exist and the extras be "
    "declared in pyproject.toml",
    ("ros2", None): "runs on the robot, with ROS 2: `ros2 bag record` and `play`'s options "
    "are parsed, and a recording's topics must be those gaintune identify reads by default",
}
# Run here as they are parsed: `gaintune ... --help`, `gaintune studies`, `cd`, `export`,
# `source` (the file must exist) and `curl` (sent to the app in-process, on a temporary
# SQLite database, no worker).


@dataclass(frozen=True)
class Command:
    page: str
    line: int
    argv: tuple[str, ...]
    cwd: Path
    env: dict[str, str] = field(default_factory=dict)
    text: str = ""  # the line as shown, continuations joined
    # a `cd` into a copy that `gaintune studies --copy-to` made: the shipped folder it is
    # a copy of (the copy exists only where the commands are run)
    copy_of: Path | None = None

    @property
    def key(self) -> tuple[str, str | None]:
        program = self.argv[0]
        if program == "gaintune":
            words = [a for a in self.argv[1:] if not a.startswith("-")]
            return program, words[0] if words else None
        return program, None

    def __str__(self) -> str:
        return f"{self.page}:{self.line}: {shlex.join(self.argv)}"


def commands_of(path: Path) -> list[Command]:
    """The commands of every fenced bash block of one page."""
    text = path.read_text()
    found = []
    for block in BASH_BLOCK.finditer(text):
        first_line = text.count("\n", 0, block.start(1)) + 1
        cwd = ROOT
        copies: dict[Path, Path] = {}
        logical, start = "", first_line
        for offset, raw in enumerate(block.group(1).splitlines()):
            if not logical:
                start = first_line + offset
            if raw.endswith("\\"):
                logical += raw[:-1] + " "
                continue
            shown = logical + raw
            words = shlex.split(shown, comments=True)
            logical = ""
            env = {}
            while words and re.fullmatch(r"[A-Z_][A-Z0-9_]*=.*", words[0]):
                name, _, value = words.pop(0).partition("=")
                env[name] = value
            if not words:
                continue
            command = Command(str(path.relative_to(ROOT)), start, tuple(words), cwd, env, shown)
            if words[:2] == ["gaintune", "studies"] and "--copy-to" in words:
                copies[(cwd / words[words.index("--copy-to") + 1]).resolve()] = SHIPPED
            if words[0] == "cd":
                cwd = (cwd / words[1]).resolve()
                for copy, shipped in copies.items():
                    if cwd.is_relative_to(copy):
                        cwd = shipped / cwd.relative_to(copy)
                        command = replace(command, copy_of=cwd)
            found.append(command)
    return found


ALL_COMMANDS = [c for page in PAGES for c in commands_of(page)]


# ---------------------------------------------------------------- the checkers


def gaintune_context(argv: tuple[str, ...]) -> None:
    """Parse a gaintune command line with the application's own click commands.

    Raises typer's (vendored click's) UsageError for an unknown option, a missing
    argument or a value of the wrong type, as `gaintune` itself would report it.
    """
    group = typer.main.get_command(app)
    parent = typer.Context(group, info_name="gaintune")
    name, *rest = argv[1:]
    command = group.get_command(parent, name)  # type: ignore[attr-defined]
    assert command is not None, f"gaintune has no command {name!r}"
    with command.make_context(name, list(rest), parent=parent):
        pass


def check_gaintune_values(command: Command) -> None:
    """The names and repository files a parsed command refers to exist."""
    argv = command.argv
    for option, known in (("--controller", {*CONTROLLERS, "all"}), ("--optimizer", OPTIMIZERS)):
        for i, word in enumerate(argv[:-1]):
            if word == option:
                assert argv[i + 1] in known, f"{command}: {option} {argv[i + 1]} is not registered"
    for word in argv[1:]:
        if word.startswith(("studies/", "scenarios/", "benchmarks/")) or word.endswith(".urdf"):
            assert (command.cwd / word).exists(), f"{command}: {word} does not exist"
    if command.key == ("gaintune", "submit") and not argv[2].endswith(".yaml"):
        assert (ROOT / "studies" / f"{argv[2]}.yaml").exists(), f"{command}: no study {argv[2]}"


def check_gaintune(command: Command, capsys: pytest.CaptureFixture[str]) -> None:
    if "--help" in command.argv:  # cheap: runs for real
        assert main(list(command.argv[1:])) == 0, str(command)
        assert "Usage" in capsys.readouterr().out
        return
    if command.key == ("gaintune", "studies"):  # cheap: runs for real, in a scratch folder
        with tempfile.TemporaryDirectory() as scratch:
            cwd = Path.cwd()
            os.chdir(scratch)
            try:
                assert main(list(command.argv[1:])) == 0, str(command)
            finally:
                os.chdir(cwd)
        assert "examples/quick" in capsys.readouterr().out
        return
    if runner_of(command) is None:
        assert command.key in PARSED_ONLY, f"{command}: run it in a test or list it in PARSED_ONLY"
    gaintune_context(command.argv)
    check_gaintune_values(command)


class ParsedError(Exception):
    """Raised in place of a script's work once its argument parser has accepted argv."""


def parse_script(script: Path, args: list[str]) -> argparse.Namespace:
    """A script's `main()` up to its `parse_args()`: argparse's own errors exit with 2."""
    module: ModuleType
    if script.parent == ROOT / "benchmarks":
        module = importlib.import_module(f"benchmarks.{script.stem}")
    else:
        spec = importlib.util.spec_from_file_location(f"docs_{script.stem}", script)
        assert spec is not None and spec.loader is not None
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
    parse_args = argparse.ArgumentParser.parse_args
    parsed: list[argparse.Namespace] = []

    def parse_then_stop(self: argparse.ArgumentParser, *a: object, **k: object) -> None:
        parsed.append(parse_args(self, *a, **k))  # type: ignore[arg-type]
        raise ParsedError

    with (
        mock.patch.object(argparse.ArgumentParser, "parse_args", parse_then_stop),
        mock.patch.object(sys, "argv", [str(script), *args]),
        pytest.raises(ParsedError),
    ):
        module.main()
    return parsed[0]


def check_python(command: Command) -> None:
    if command.argv[1] == "-m":  # python -m benchmarks.NAME: the script benchmarks/NAME.py
        module, *args = command.argv[2:]
        assert module.startswith("benchmarks."), f"{command}: only the benchmarks are checked"
        script = command.cwd / (module.replace(".", "/") + ".py")
        assert script.is_file(), f"{command}: no {script.relative_to(command.cwd)}"
        parse_script(script, args)
        return
    script, *args = command.argv[1:]
    assert not script.startswith("-"), f"{command}: only `python SCRIPT ...` is checked"
    parse_script(command.cwd / script, args)


def check_make(command: Command) -> None:
    env = {**os.environ, **command.env}
    done = subprocess.run(
        ["make", "-n", *command.argv[1:]], cwd=command.cwd, env=env, capture_output=True
    )
    assert done.returncode == 0, f"{command}: {done.stderr.decode()}"


def check_dask(command: Command) -> None:
    from distributed.cli import dask_scheduler, dask_worker

    commands = {"scheduler": dask_scheduler.main, "worker": dask_worker.main}
    name, *rest = command.argv[1:]
    assert name in commands, f"{command}: dask {name} is not checked"
    with commands[name].make_context(f"dask {name}", rest):
        pass


def check_pip(command: Command) -> None:
    argv = command.argv
    assert argv[1] == "install", str(command)
    extras = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"][
        "optional-dependencies"
    ]
    for i, word in enumerate(argv):
        if word in ("-c", "-r"):
            assert (command.cwd / argv[i + 1]).is_file(), f"{command}: no {argv[i + 1]}"
        match = re.fullmatch(r"\.\[(.+)\]", word)
        if match:
            assert set(match.group(1).split(",")) <= set(extras), f"{command}: unknown extra"


def check_ros2(command: Command) -> None:
    """`ros2 bag record` and `ros2 bag play` with the options of rosbag2's CLI the docs
    use (humble to kilted: topics as arguments, -o, -s; a bag, --remap); a recording
    holds the topics a bag is read from."""
    from gaintune.ident.rosbag_log import CONTROLLER_STATE_TOPIC, JOINT_STATES_TOPIC

    verb = command.argv[1:3]
    assert verb in (("bag", "record"), ("bag", "play")), f"{command}: {verb} is not checked"
    parser = argparse.ArgumentParser(prog=f"ros2 bag {verb[1]}")
    if verb[1] == "play":
        parser.add_argument("bag")
        parser.add_argument("--remap", nargs="+")
        parser.parse_args(command.argv[3:])
        return
    parser.add_argument("topics", nargs="+")
    parser.add_argument("-o", "--output")
    parser.add_argument("-s", "--storage", choices=["sqlite3", "mcap"])
    recorded = parser.parse_args(command.argv[3:]).topics
    assert {CONTROLLER_STATE_TOPIC, JOINT_STATES_TOPIC} <= set(recorded), str(command)


def curl_request(command: Command) -> tuple[str, str, dict[str, str], str | None]:
    """(method, path, headers, body) of a curl command line."""
    method, url, headers, body = None, None, {}, None
    words = list(command.argv[1:])
    while words:
        word = words.pop(0)
        if word == "-X":
            method = words.pop(0)
        elif word == "-H":
            name, _, value = words.pop(0).partition(":")
            headers[name.strip()] = value.strip()
        elif word == "-d":
            body = words.pop(0)
        elif word.startswith("-"):
            assert set(word[1:]) <= set("sOJLf"), f"{command}: curl option {word} not checked"
        else:
            url = word
    assert url is not None, str(command)
    path = re.sub(r"^(https?://)?[^/]+", "", url)
    return method or ("POST" if body is not None else "GET"), path, headers, body


@dataclass
class Service:
    """The app in-process on a temporary SQLite database, with one queued job (no worker)."""

    client: Any
    job_id: str


# routes that answer 409 until a worker has finished the job, which no test here runs
NEEDS_A_RESULT = ("/result", "/gains.yaml", "/responses", "/ros2_control.yaml")


@pytest.fixture(scope="module")
def service(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Service]:
    from fastapi.testclient import TestClient

    from gaintune.api.settings import Settings

    data = tmp_path_factory.mktemp("docs-service")
    settings = Settings(data_dir=data, db_url=f"sqlite:///{data / 'jobs.sqlite'}")
    with TestClient(migrated_app(settings)) as client:
        job = {"controller": "pid", "study": "examples/quick", "iterations": 1, "particles": 4}
        answer = client.post("/jobs", json=job)
        assert answer.status_code == 201, answer.text
        yield Service(client, answer.json()["id"])


def check_curl(command: Command, service: Service) -> None:
    """Sent to the app with the same method, path, headers and body; `$JOB_ID` is a job."""
    method, path, headers, body = curl_request(command)
    path = path.replace("$JOB_ID", service.job_id)
    answer = service.client.request(method, path, headers=headers, content=body)
    if answer.status_code == 409 and path.split("?")[0].endswith(NEEDS_A_RESULT):
        return
    assert answer.status_code < 400, f"{command}: {answer.status_code} {answer.text}"


def check_shell(command: Command) -> None:
    """`export` and `source` lines run in bash with the project's venv on the PATH."""
    if command.argv[0] == "source":
        assert (command.cwd / command.argv[1]).is_file(), str(command)
        return
    path = f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}"
    done = subprocess.run(
        ["bash", "-c", f"set -eu; {command.text}"],
        cwd=command.cwd,
        env={**os.environ, "PATH": path},
        capture_output=True,
    )
    assert done.returncode == 0, f"{command}: {done.stderr.decode()}"


def check(command: Command, capsys: pytest.CaptureFixture[str], service: Service) -> None:
    program = command.argv[0]
    if program == "gaintune":
        check_gaintune(command, capsys)
    elif program == "cd":
        assert (command.copy_of or command.cwd.joinpath(command.argv[1])).is_dir(), str(command)
    elif program in ("export", "source"):
        check_shell(command)
    elif program == "curl":
        check_curl(command, service)
    else:
        assert command.key in PARSED_ONLY, f"{command}: no check for {program}"
        checks = {"python": check_python, "make": check_make, "dask": check_dask}
        {**checks, "pip": check_pip, "ros2": check_ros2}[program](command)


# ---------------------------------------------------------------- the tests


@pytest.mark.parametrize("command", ALL_COMMANDS, ids=str)
def test_command_shown_in_the_docs(
    command: Command, capsys: pytest.CaptureFixture[str], service: Service
) -> None:
    check(command, capsys, service)


@pytest.mark.parametrize(
    "line",
    [
        "gaintune tune studies/examples/quick.yaml --controler pid --out best.yaml",
        "gaintune tune studies/examples/quick.yaml --out best.yaml",
        "gaintune tune studies/examples/quick.yaml --controller pid --iterations many --out b.yaml",
        "gaintune tune studies/examples/quick.yaml --controller pdi --out best.yaml",
        "gaintune tune studies/examples/quik.yaml --controller pid --out best.yaml",
        "gaintune tunes studies/examples/quick.yaml",
        "gaintune submit examples/quik --controller pid",
        "python -m benchmarks.sim_throughput --jsn",
        "python -m benchmarks.no_such_benchmark",
        "make nosuchtarget",
        "dask worker --no-such-option 1",
        "pip install -e .[nosuchextra]",
        "ros2 bag record -o run /joint_states",
        "ros2 bag play",
        "ros2 bag record -s rosbag1 /joint_states /joint_trajectory_controller/controller_state",
        "curl -s http://127.0.0.1:8000/nosuch",
        'curl -s -X POST localhost:8000/jobs -d \'{"controller": "pid"}\'',
        "gaintune tune --hepl",
        "ls docs",
    ],
)
def test_a_command_that_does_not_parse_fails(
    line: str, tmp_path: Path, capsys: pytest.CaptureFixture[str], service: Service
) -> None:
    page = tmp_path / "page.md"
    page.write_text(f"```bash\n{line}\n```\n")
    with mock.patch(f"{__name__}.ROOT", tmp_path):
        (command,) = commands_of(page)
    command = Command(command.page, command.line, command.argv, ROOT, command.env, command.text)
    with pytest.raises((AssertionError, click.ClickException, typer.TyperException, SystemExit)):
        check(command, capsys, service)


def test_the_blocks_are_split_into_commands(tmp_path: Path) -> None:
    page = tmp_path / "page.md"
    page.write_text(
        "text\n\n```bash\n# a comment\ncd studies  # go there\n"
        "gaintune tune examples/quick.yaml --controller pid \\\n    --out best.yaml\n"
        "X=1 make demo\n```\n\n```yaml\nnot: a command\n```\n"
    )
    with mock.patch(f"{__name__}.ROOT", tmp_path):
        found = commands_of(page)
    assert [c.argv[0] for c in found] == ["cd", "gaintune", "make"]
    assert found[1].argv[-2:] == ("--out", "best.yaml") and found[1].line == 6
    assert found[1].cwd == (tmp_path / "studies").resolve()
    assert found[2].env == {"X": "1"}


def test_every_page_shows_commands_and_every_program_is_checked() -> None:
    assert len(ALL_COMMANDS) > 50
    pages = {c.page for c in ALL_COMMANDS}
    assert "README.md" in pages and "docs/getting-started.md" in pages
    programs = {c.argv[0] for c in ALL_COMMANDS}
    assert programs <= {"gaintune", "cd", "export", "source", "curl"} | {
        program for program, _ in PARSED_ONLY
    }


def test_the_readme_is_the_front_door() -> None:
    lines = (ROOT / "README.md").read_text().splitlines()
    assert 150 <= len(lines) <= 250
    text = "\n".join(lines)
    for command in ("make demo", "make test"):
        assert command in text


def anchors_of(page: Path) -> set[str]:
    text = BASH_BLOCK.sub("", page.read_text())
    return {
        slugify(heading.strip(), "-")
        for heading in re.findall(
            r"^#+ (.+)$", re.sub(r"^```.*?^```", "", text, flags=re.M | re.S), re.M
        )
    }


def test_the_readme_links_into_the_docs_and_nothing_outside_the_repository() -> None:
    readme = (ROOT / "README.md").read_text()
    links = re.findall(r"\]\(([^)\s]+)\)", readme)
    assert any(link.startswith("docs/") for link in links)
    for link in links:
        if re.match(r"https?://", link):
            continue
        target, _, anchor = link.partition("#")
        path = (ROOT / target).resolve()
        assert path.is_relative_to(ROOT) and path.exists(), f"README links to {link}"
        if anchor:
            assert anchor in anchors_of(path), f"README links to {link}: no such heading"
    for page in PAGES:
        text = page.read_text()
        assert "../shared" not in text and "SPEC.md" not in text, page


def test_the_reference_covers_every_top_level_package() -> None:
    """Each package the wheel installs is rendered by a `::: package` directive."""
    found = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"][
        "find"
    ]["include"]
    packages = {name.rstrip("*") for name in found}
    directives = {
        line.removeprefix("::: ").strip()
        for page in (DOCS / "reference").glob("*.md")
        for line in page.read_text().splitlines()
        if line.startswith("::: ")
    }
    for package in packages:
        assert any(d == package or d.startswith(f"{package}.") for d in directives), package


def nav_pages(entries: object) -> set[str]:
    """The page files of mkdocs.yml's nav, at any depth."""
    if isinstance(entries, str):
        return {entries}
    if isinstance(entries, list):
        return set().union(*(nav_pages(e) for e in entries))
    if isinstance(entries, dict):
        return set().union(*(nav_pages(v) for v in entries.values()))
    return set()


def test_the_manual_is_a_material_site_of_the_issues_pages_built_strictly_by_make_test() -> None:
    """Issue 26 item 3: MkDocs with the Material theme, the API reference by mkdocstrings,
    the pages a newcomer needs in the nav, and `mkdocs build --strict` in `make test`."""
    config = yaml.safe_load((ROOT / "mkdocs.yml").read_text())
    assert config["theme"]["name"] == "material" and config["strict"] is True
    plugins = {next(iter(p)) if isinstance(p, dict) else p for p in config["plugins"]}
    assert "mkdocstrings" in plugins
    pages = nav_pages(config["nav"])
    needed = ["getting-started", "studies", "controllers", "robustness", "identification"]
    needed += ["service", "dashboard", "ros2-control", "architecture", "performance"]
    assert {f"{name}.md" for name in [*needed, "security"]} <= pages
    assert any(page.startswith("reference/") for page in pages)
    # what `make test` runs, as make itself expands it (lint runs beside the suite)
    planned = subprocess.run(
        ["make", "-n", "--no-print-directory", "test"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    assert "mkdocs build --strict" in planned and "pytest" in planned


def test_every_gain_of_every_controller_is_documented() -> None:
    page = (DOCS / "controllers.md").read_text()
    for name, spec in CONTROLLERS.items():
        assert f"(`{name}`)" in page, f"controllers.md has no section for {name}"
        for gain in spec.gains:
            assert f"`{gain.name}`" in page, f"controllers.md does not describe {name}.{gain.name}"


def test_the_pages_images_exist() -> None:
    for page in DOCS.glob("*.md"):
        for image in re.findall(r"!\[[^\]]*\]\(([^)]+)\)", page.read_text()):
            assert (page.parent / image).is_file(), f"{page.name}: {image}"


# ---------------------------------------------------------------- the tour, for real

TOUR = ("tune", "simulate", "robustness", "export")  # the README's, run as shown


def identification_example() -> list[Command]:
    """docs/identification.md's worked example: its `cd` into a copy of the shipped
    folder, and the commands that follow it there."""
    example = SHIPPED / "examples" / "identify"
    shown = commands_of(DOCS / "identification.md")
    start = next(i for i, c in enumerate(shown) if c.copy_of == example)
    steps = [shown[start]]
    for command in shown[start + 1 :]:
        if command.argv[0] == "cd" or command.cwd != example:
            break
        steps.append(command)
    return steps


@pytest.mark.slow
@pytest.mark.timeout(1800)  # a first run compiles six controllers' kernels
def test_the_readme_tour_runs(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Tune, look and export exactly as the README's tour shows, in a scratch folder."""
    (tmp_path / "studies").symlink_to(ROOT / "studies")
    tour = [
        c
        for c in commands_of(ROOT / "README.md")
        if c.key in {("gaintune", n) for n in TOUR} and "--help" not in c.argv
    ]
    assert [c.key[1] for c in tour] == [
        "tune",
        "simulate",
        "robustness",
        "simulate",
        "tune",
        "export",
    ]
    cwd = Path.cwd()
    os.chdir(tmp_path)
    try:
        for command in tour:
            assert main(list(command.argv[1:])) == 0, str(command)
    finally:
        os.chdir(cwd)
    assert (tmp_path / "dosmc.png").is_file()
    assert "gains:" in (tmp_path / "ros2_pid_params.yaml").read_text()


@pytest.mark.slow
@pytest.mark.timeout(1800)
def test_the_identification_example_runs(tmp_path: Path) -> None:
    """docs/identification.md's worked example, exactly as shown, on a copy of its folder,
    as the page makes one (`gaintune studies --copy-to`: its step 3 writes
    scenarios/calibrated.yaml, which the package ships)."""
    example = SHIPPED / "examples" / "identify"
    shutil.copytree(example, tmp_path / "identify")
    steps = identification_example()
    assert [c.key[1] if c.argv[0] == "gaintune" else c.argv[0] for c in steps] == [
        "cd",
        "excite",
        "identify",
        "tune",
        "export",
    ]
    cwd = Path.cwd()
    os.chdir(tmp_path / "identify")
    try:
        for command in steps[1:]:
            assert command.cwd == example
            assert main(list(command.argv[1:])) == 0, str(command)
    finally:
        os.chdir(cwd)
    work = tmp_path / "identify"
    assert (work / "fit.png").is_file()
    assert "calibration:" in (work / "scenarios" / "calibrated.yaml").read_text()
    _check_the_worked_example(example, work)
    # the exported ros2_pid's clamps lie inside the elbow's URDF effort limit, 20 Nm
    exported = yaml.safe_load((tmp_path / "identify" / "ros2_pid_params.yaml").read_text())
    elbow = exported["joint_trajectory_controller"]["ros__parameters"]["gains"]["elbow"]
    for clamp in ("i_clamp", "u_clamp"):
        assert (elbow[f"{clamp}_min"], elbow[f"{clamp}_max"]) == (-20.0, 20.0), clamp


def _check_the_worked_example(shipped: Path, work: Path) -> None:
    """The plan is the one the shipped log followed; the fit recovers truth.yaml (the
    plant that made the log) and writes the calibrated scenario the package ships."""
    plan = np.loadtxt(work / "plan.csv", delimiter=",", skiprows=1)
    logged = read_log(shipped / "log.csv", 0.001)
    np.testing.assert_allclose(plan[:, 1], logged.reference_rad, atol=1e-9)
    truth = load_scenario(shipped / "scenarios" / "truth.yaml")
    calibrated = load_scenario(work / "scenarios" / "calibrated.yaml")
    assert calibrated.control_delay_steps == truth.control_delay_steps
    assert calibrated.inertia_scale == pytest.approx(truth.inertia_scale, rel=0.01)
    assert calibrated.friction.viscous_nm_s == pytest.approx(truth.friction.viscous_nm_s, rel=0.01)
    written = yaml.safe_load((work / "scenarios" / "calibrated.yaml").read_text())
    ships = yaml.safe_load((shipped / "scenarios" / "calibrated.yaml").read_text())
    for key in ("inertia_scale", "control_delay_steps"):
        assert written[key] == pytest.approx(ships[key], rel=1e-6), key
    fitted = (("friction", "coulomb_nm"), ("friction", "viscous_nm_s"), ("payload", "mass_kg"))
    for key, name in fitted:
        assert written[key][name] == pytest.approx(ships[key][name], rel=1e-6), (key, name)


# ---------------------------------------------------------------- every other command, for real


def runner_of(command: Command) -> str | None:
    """The slow test below that runs this command for real, if one does."""
    if command.argv[0] != "gaintune" or any(word in NOT_RUN for word in command.argv):
        return None
    name = command.key[1]
    if command.page == "README.md" and name in TOUR:
        return "test_the_readme_tour_runs"
    if command.page == "docs/identification.md":
        example = identification_example()
        return "test_the_identification_example_runs" if command in example else None
    if name in RUN_ON_A_PAGE:
        return "test_the_pages_commands_run"
    if name in RUN_ON_A_SERVICE:
        return "test_the_service_commands_run"
    return None


def small_budget(argv: tuple[str, ...]) -> list[str]:
    """A tuning command with SMALL_BUDGET's iterations and particles, in place of its own
    or its study's."""
    words = list(argv)
    if argv[1] in ("tune", "batch", "submit"):
        for option, value in SMALL_BUDGET.items():
            if option in words:
                words[words.index(option) + 1] = value
            else:
                words += [option, value]
    return words


def recorded_response(path: Path) -> None:
    """A recording for `gaintune metrics --csv`: a 0.5 rad step answered in 0.1 s."""
    t = [i * 0.001 for i in range(2001)]
    rows = [f"{ti:.3f},0.5,{0.5 * (1 - math.exp(-ti / 0.1)):.6f}" for ti in t]
    path.write_text("t,ref,y\n" + "\n".join(rows) + "\n")


def demo_result(controller: str) -> list[str]:
    """`make demo`'s best-gain file of one controller, on the small budget."""
    out = f"results/quick/{controller}.yaml"
    tune = ("gaintune", "tune", "studies/examples/quick.yaml", "--controller", controller)
    return small_budget((*tune, "--out", out))[1:]


# what a page's commands read that none of its commands writes: `make demo`'s results (a
# robot's recorded response is `recorded_response`'s)
SEEDS = {f"results/quick/{name}.yaml": demo_result(name) for name in ("pid", "dosmc")}

PAGES_RUN = sorted({c.page for c in ALL_COMMANDS if runner_of(c) == "test_the_pages_commands_run"})


@pytest.mark.slow
@pytest.mark.timeout(900)
@pytest.mark.parametrize("page", PAGES_RUN)
def test_the_pages_commands_run(page: str, tmp_path: Path) -> None:
    """A page's tune, batch, simulate, robustness, export and metrics commands, in the
    page's order in one scratch folder (the studies linked in), each on what the commands
    before it wrote, tuning on a small budget; each exits with 0 and writes what its
    --out and --plot name."""
    (tmp_path / "studies").symlink_to(ROOT / "studies")
    shown = [c for c in commands_of(ROOT / page) if runner_of(c) == "test_the_pages_commands_run"]
    assert shown
    cwd = Path.cwd()
    os.chdir(tmp_path)
    try:
        for command in shown:
            assert command.cwd == ROOT, f"{command}: runs in the repository's root"
            for word in command.argv:
                if word in SEEDS and not Path(word).exists():
                    assert main(SEEDS[word]) == 0, SEEDS[word]
                if word == "response.csv" and not Path(word).exists():
                    recorded_response(Path(word))
            argv = small_budget(command.argv)
            assert main(argv[1:]) == 0, str(command)
            for option in ("--out", "--plot"):
                if option in argv:
                    assert Path(argv[argv.index(option) + 1]).exists(), f"{command}: {option}"
    finally:
        os.chdir(cwd)


def serve_as_shown(command: Command, workers: bool) -> list[str]:
    """A `gaintune serve` line as shown, on a free loopback port: `--host 0.0.0.0` (an
    address no test listens on) becomes 127.0.0.1, `--port` a free one, and without
    `workers` `--workers` is 0 (a server only started and stopped)."""
    words = list(command.argv[1:])
    if not workers:
        if "--workers" in words:
            words[words.index("--workers") + 1] = "0"
        else:
            words += ["--workers", "0"]
    if "--host" in words:
        words[words.index("--host") + 1] = "127.0.0.1"
    port = str(free_port())
    if "--port" in words:
        words[words.index("--port") + 1] = port
    else:
        words += ["--port", port]
    return [sys.executable, "-m", "gaintune", *words]


def serve_port(argv: list[str]) -> int:
    return int(argv[argv.index("--port") + 1])


@pytest.mark.slow
@pytest.mark.timeout(900)
def test_the_service_commands_run(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """Every `gaintune serve` the docs show starts in a scratch folder (its default data
    folder `data/`), answers /healthz, and stops on SIGTERM; the first of them (the
    README's) with its workers and the dashboard, and against it every client command
    shown runs in the docs' order:
    submit on a small budget, jobs, wait and download (`$JOB_ID`: the prefix `gaintune
    jobs` prints of the last job submitted) and prune."""
    shown = [c for c in ALL_COMMANDS if runner_of(c) == "test_the_service_commands_run"]
    serves = [c for c in shown if c.key == ("gaintune", "serve")]
    clients = [c for c in shown if c.key != ("gaintune", "serve")]
    assert serves[0].page == "README.md" and clients
    variants = list({(c.argv, tuple(sorted(c.env.items()))): c for c in serves}.values())
    (tmp_path / "studies").symlink_to(ROOT / "studies")  # the commands run from the root
    base = {**os.environ, "GAINTUNE_POLL_SECONDS": "0.1"}
    first = variants[0]
    for variant in [*variants[1:], first]:
        argv = serve_as_shown(variant, workers=variant is first)
        port = serve_port(argv)
        env = {**base, **variant.env}
        server = launch(argv, tmp_path / "logs", port, cwd=tmp_path, env=env)
        try:
            with server.client() as client:
                assert client.get("/healthz").status_code == 200, str(variant)
                if variant is not first:
                    continue
                assert "<html" in client.get("/").text.lower()
                monkeypatch.setenv("GAINTUNE_SERVER", server.url)
                monkeypatch.chdir(tmp_path)
                job_prefix = None
                for command in clients:
                    argv_run = small_budget(command.argv)
                    if "--server" in argv_run:
                        argv_run[argv_run.index("--server") + 1] = server.url
                    if "$JOB_ID" in argv_run:
                        assert job_prefix, f"{command}: no job submitted before it"
                        argv_run[argv_run.index("$JOB_ID")] = job_prefix
                    assert main(argv_run[1:]) == 0, f"{command}\n{server.log_tail()}"
                    if command.key == ("gaintune", "submit"):
                        jobs = client.get("/jobs").json()["data"]
                        job_prefix = max(jobs, key=lambda j: j["created_at"])["id"][:8]
                    for option in ("--out",):
                        if option in argv_run:
                            assert Path(argv_run[argv_run.index(option) + 1]).is_file(), command
                capsys.readouterr()
        finally:
            server.process.send_signal(signal.SIGTERM)
            server.process.wait(30)
        assert server.process.returncode == 128 + signal.SIGTERM, server.log_tail()
