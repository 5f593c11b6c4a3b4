"""No module of the package is longer than 400 lines, and no function longer than 60
(issue 27, item 4) unless the comment right above it says why: past that, a reader no
longer holds the whole of it at once, and it usually holds more than one thing.

A function's length is its body's lines, from the first statement after its docstring
to its last line: the docstring is documentation, and the signature declarations (a
command's options take a line each). Walks the package's syntax trees."""

from __future__ import annotations

import ast
from collections.abc import Iterator
from pathlib import Path

from tests.conftest import ROOT

PACKAGE = ROOT / "gaintune"
MOST_MODULE_LINES = 400
MOST_FUNCTION_LINES = 60
# the comment above a function that may be longer starts so, and goes on with the why
WHY_LONGER = "# Longer than 60 lines"

Function = ast.FunctionDef | ast.AsyncFunctionDef


def modules() -> Iterator[Path]:
    yield from sorted(PACKAGE.rglob("*.py"))


def functions(tree: ast.Module) -> Iterator[Function]:
    for node in ast.walk(tree):
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
            yield node


def body_lines(node: Function) -> int:
    """The function's lines without its signature and docstring."""
    body = node.body
    first = body[0]
    has_docstring = (
        isinstance(first, ast.Expr)
        and isinstance(first.value, ast.Constant)
        and isinstance(first.value.value, str)
    )
    if has_docstring:
        if len(body) == 1:
            return 0
        first = body[1]
    assert node.end_lineno is not None
    return node.end_lineno - first.lineno + 1


def says_why(lines: list[str], node: Function) -> bool:
    """Whether the comment block right above the function (and its decorators) starts
    with WHY_LONGER and goes on to give a reason."""
    top = min([node.lineno, *(d.lineno for d in node.decorator_list)]) - 1  # 0-based
    block: list[str] = []
    for line in reversed(lines[:top]):
        if not line.strip().startswith("#"):
            break
        block.insert(0, line.strip())
    return bool(block) and block[0].startswith(WHY_LONGER) and len(" ".join(block)) > 80


def test_no_module_is_longer_than_400_lines() -> None:
    long = {
        str(path.relative_to(PACKAGE)): n
        for path in modules()
        if (n := len(path.read_text().splitlines())) > MOST_MODULE_LINES
    }
    assert long == {}, f"split by what they hold: {long}"


def test_no_function_is_longer_than_60_lines_unless_a_comment_says_why() -> None:
    long: dict[str, int] = {}
    for path in modules():
        text = path.read_text()
        lines = text.splitlines()
        for node in functions(ast.parse(text)):
            n = body_lines(node)
            if n > MOST_FUNCTION_LINES and not says_why(lines, node):
                long[f"{path.relative_to(PACKAGE)}:{node.lineno} {node.name}"] = n
    assert long == {}, f"split, or say why above the def ({WHY_LONGER}...): {long}"


def test_the_measures_count_what_they_say() -> None:
    """The checks are not vacuous: a planted long function is seen, and its comment
    excuses it only with a reason."""
    body = "".join(f"    x{i} = {i}\n" for i in range(MOST_FUNCTION_LINES + 1))
    planted = f'def long() -> None:\n    """Doc\n    string."""\n{body}'
    (node,) = functions(ast.parse(planted))
    assert body_lines(node) == MOST_FUNCTION_LINES + 1
    assert not says_why(planted.splitlines(), node)
    bare = f"{WHY_LONGER}\n{planted}"
    assert not says_why(bare.splitlines(), next(functions(ast.parse(bare))))
    why = f"{WHY_LONGER} on purpose: the loop nest is one function, so that\n# numba sees it\n"
    excused = why + planted
    assert says_why(excused.splitlines(), next(functions(ast.parse(excused))))
