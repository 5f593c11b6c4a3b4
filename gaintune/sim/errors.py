"""The one base of every error that a user's input can cause.

Front ends (the CLI, the HTTP API) turn an `InputError` into a message naming the
field (exit code 2, or a 4xx); anything else is a bug and keeps its traceback.
"""

from __future__ import annotations


class InputError(ValueError):
    """Bad input: an unknown name, a value out of bounds, a file that does not validate."""
