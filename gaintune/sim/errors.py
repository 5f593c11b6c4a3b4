"""The one base of every error that a user's input can cause.

Front ends (the CLI, the HTTP API) turn an `InputError` into a message naming the
field (exit code 2, or a 4xx); anything else is a bug and keeps its traceback.
"""

from __future__ import annotations

from collections.abc import Iterable


def not_registered(name: str, registry: Iterable[str], *, kind: str) -> str:
    """The one wording of a name no registry holds (a controller, an optimiser), for the
    error of whichever layer finds it: "'lqr' is not registered; controllers: pid, ..."."""
    return f"{name!r} is not registered; {kind}: {', '.join(registry)}"


class InputError(ValueError):
    """Bad input: an unknown name, a value out of bounds, a file that does not validate."""
