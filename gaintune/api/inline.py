"""What a request's inline scenarios may hold: no path to a file anywhere, bounded sizes.

Only two things in a request resolve to files on the server: an uploaded robot's id
(`api.robots`) and a study's name under the studies folder (`api.specs.study_path`).
Everything else a scenario could name a file with is refused wherever it appears in an
inline entry: at any depth of its mapping, and in anything its `vary:` would set (a
dotted field such as `robot.urdf`, or a mapping value such as `robot: [{urdf: ...}]`).
Each check walks the request once: linear in its size, before any work.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from gaintune.sim.errors import InputError
from gaintune.tuner.matrix import MAX_MATRIX, matrix_size

# keys that name a file in a scenario or a study entry: an entry's scenario file, a URDF
# and its mesh folders, an identification log, another study's gains, optuna's storage
PATH_KEYS = frozenset({"file", "urdf", "package_dirs", "log", "gains_from", "storage"})
MAX_NAME_CHARS = 200
MAX_DEPTH = 32  # a scenario's deepest field is 4 levels down
# scalars of all inline scenarios after `vary:` expansion (a table reference's samples
# count one each): bounds the memory of expanding a matrix before anything is simulated
MAX_EXPANDED_VALUES = 2_000_000


def check_inline(entries: list[dict[str, Any]], key: str) -> None:
    """Refuse a path, an oversized name or matrix in a request's inline `key` entries;
    InputError naming the field."""
    for i, entry in enumerate(entries):
        where = f"{key}.{i}"
        fields = {k: v for k, v in entry.items() if k != "vary"}
        _refuse_paths(fields, where, 0)
        name = entry.get("name")
        if isinstance(name, str):
            check_name(name, f"{where}.name")
        vary = entry.get("vary")
        if isinstance(vary, Mapping):
            for field, values in vary.items():
                if field in ("sample", "seed"):
                    continue
                _refuse_vary_paths(str(field), values, f"{where}.vary")


def check_name(name: str, field: str) -> None:
    """A name of at most MAX_NAME_CHARS printable characters."""
    if len(name) > MAX_NAME_CHARS:
        raise InputError(f"{field}: {len(name)} characters, above {MAX_NAME_CHARS}")
    if not name.isprintable():
        raise InputError(f"{field}: control characters (a NUL byte, a newline) are not allowed")


def _refuse_paths(value: Any, where: str, depth: int) -> None:
    if depth > MAX_DEPTH:
        raise InputError(f"{where}: nested deeper than {MAX_DEPTH} levels")
    if isinstance(value, Mapping):
        for k, v in value.items():
            field = f"{where}.{k}"
            if k in PATH_KEYS:
                raise InputError(f"{field}: inline scenarios cannot name files on the server")
            if k == "robot" and not isinstance(v, str):
                raise InputError(
                    f"{field}: inline scenarios cannot name URDF files; upload the URDF "
                    "(POST /robots) and set the job's `robot` to its id"
                )
            _refuse_paths(v, field, depth + 1)
    elif isinstance(value, list):
        for j, item in enumerate(value):
            _refuse_paths(item, f"{where}.{j}", depth + 1)


def _refuse_vary_paths(field: str, values: Any, where: str) -> None:
    """What `vary: {field: values}` would set, refused as if written in the entry."""
    parts = field.split(".")
    options = values if isinstance(values, list) else [values]
    for value in options:
        nested: Any = value
        for part in reversed(parts):
            nested = {part: nested}
        _refuse_paths(nested, where, 0)


def scalars(value: Any) -> int:
    """The scalars (leaves) of a JSON value."""
    if isinstance(value, Mapping):
        return sum(scalars(v) for v in value.values())
    if isinstance(value, list):
        return sum(scalars(v) for v in value)
    return 1


def check_expansion(entries: list[dict[str, Any]], key: str) -> int:
    """The scenarios `entries` expand to, refused above MAX_MATRIX (a matrix's size is
    a product: Python ints, no wrap) or above MAX_EXPANDED_VALUES scalars."""
    total_scenarios = 0
    total_values = 0
    for i, entry in enumerate(entries):
        vary = entry.get("vary")
        count = matrix_size(vary) if isinstance(vary, Mapping) else 1
        if count > MAX_MATRIX:
            raise InputError(
                f"{key}.{i}.vary: the matrix has {count} scenarios, above {MAX_MATRIX}"
            )
        total_scenarios += count
        total_values += count * scalars({k: v for k, v in entry.items() if k != "vary"})
    if total_scenarios > MAX_MATRIX:
        raise InputError(f"{key}: {total_scenarios} scenarios in all, above {MAX_MATRIX}")
    if total_values > MAX_EXPANDED_VALUES:
        raise InputError(f"{key}: {total_values} values once expanded, above {MAX_EXPANDED_VALUES}")
    return total_scenarios
