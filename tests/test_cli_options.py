"""The commands' options: one name per concept across commands (old spellings parse but
stay out of the help), and help that lists what the registries hold."""

from __future__ import annotations

import re
from typing import Any

import pytest
import typer.main
from typer.testing import CliRunner

from gaintune.cli import app, main
from gaintune.sim.controllers import CONTROLLERS
from gaintune.tuner.best_gains import EXPORT_FORMATS
from gaintune.tuner.optimizers import OPTIMIZERS
from gaintune.tuner.ros2_control import ROS2_NODES
from tests.conftest import ROOT

QUICK = str(ROOT / "studies/examples/quick.yaml")
COMMANDS: dict[str, Any] = typer.main.get_command(app).commands  # type: ignore[attr-defined]

# the spellings one concept had in different commands: the first is the name kept
ONE_NAME = {"iterations": ("--iterations", "--iters")}
OLD_SPELLINGS = {old for names in ONE_NAME.values() for old in names[1:]}


def visible_options(command: Any) -> set[str]:
    return {
        name
        for param in command.params
        if param.param_type_name == "option" and not param.hidden
        for name in (*param.opts, *param.secondary_opts)
    }


def test_no_command_shows_an_old_spelling_and_each_concept_has_one_name() -> None:
    shown = {name: visible_options(command) for name, command in COMMANDS.items()}
    for concept, (kept, *_) in ONE_NAME.items():
        users = [name for name, options in shown.items() if kept in options]
        assert {"tune", "batch", "report", "submit"} <= set(users), concept
    for name, options in shown.items():
        assert not options & OLD_SPELLINGS, f"{name} shows {options & OLD_SPELLINGS}"


def help_text(*command: str) -> str:
    result = CliRunner().invoke(app, [*command, "--help"], env={"COLUMNS": "250"})
    assert result.exit_code == 0, result.output
    return result.output


@pytest.mark.parametrize(
    ("command", "required"),
    [("tune", ["--controller", "pid"]), ("batch", []), ("report", [])],
)
def test_an_old_spelling_still_parses_but_is_not_in_the_help(
    command: str, required: list[str]
) -> None:
    text = help_text(command)
    assert "--iterations" in text and not re.search(r"--iters\b", text)
    option = next(p for p in COMMANDS[command].params if "--iters" in p.opts)
    args = ["x", "--out", "o", *required, "--iters", "7"]
    assert COMMANDS[command].make_context(command, args).params[option.name] == 7


def dry_run(capsys: pytest.CaptureFixture[str], *options: str) -> tuple[int, str]:
    code = main(["tune", QUICK, "--controller", "pid", "--out", "x.yaml", "--dry-run", *options])
    return code, capsys.readouterr().out


def test_the_old_spelling_tunes_as_the_new_one_and_a_conflict_is_one_clear_error(
    capsys: pytest.CaptureFixture[str],
) -> None:
    code, new = dry_run(capsys, "--iterations", "7")
    assert code == 0 and new != dry_run(capsys)[1]  # 7 is not the study's iterations
    assert dry_run(capsys, "--iters", "7") == (0, new)
    assert dry_run(capsys, "--iterations", "7", "--iters", "7") == (0, new)
    assert main(["tune", QUICK, "--controller", "pid", "--out", "x.yaml", "--iterations", "7",
                 "--iters", "8"]) == 2  # fmt: skip
    error = capsys.readouterr().err
    assert error.count("\n") == 1 and error.startswith("error: --iterations")


@pytest.mark.parametrize(
    ("command", "option", "names"),
    [
        ("tune", "--controller", CONTROLLERS),
        ("tune", "--optimizer", OPTIMIZERS),
        ("batch", "--optimizer", OPTIMIZERS),
        ("submit", "--controller", CONTROLLERS),
        ("submit", "--optimizer", OPTIMIZERS),
        ("simulate", "--controller", CONTROLLERS),
        ("robustness", "--controller", CONTROLLERS),
        ("identify", "--controller", CONTROLLERS),
        ("excite", "--controller", CONTROLLERS),
        ("warmup", "--controller", CONTROLLERS),
        ("export", "--format", EXPORT_FORMATS),
        ("export", "--node", ROS2_NODES),
    ],
)
def test_help_lists_every_registered_name(command: str, option: str, names: object) -> None:
    param = next(p for p in COMMANDS[command].params if option in p.opts)
    text = help_text(command)
    for name in names:  # type: ignore[attr-defined]
        word = rf"(?<![\w-]){re.escape(name)}(?![\w-])"  # pid is not the pid in ros2_pid
        assert re.search(word, str(param.help)), f"{command} {option}: {name} not in its help"
        assert re.search(word, text), f"{command} --help: {name} missing"


def test_an_unknown_export_format_lists_the_registered_ones(
    capsys: pytest.CaptureFixture[str],
) -> None:
    assert main(["export", "whatever.yaml", "--format", "urdf"]) == 2
    error = capsys.readouterr().err
    assert all(name in error for name in EXPORT_FORMATS) and error.startswith("error: --format")
