"""Reading gain files: a plain mapping, or the best-gain YAML with gains per joint."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from gaintune.sim.errors import InputError
from gaintune.sim.scenario import load_yaml


class GainsFileError(InputError):
    """A gains file that cannot be read; the message names the file and the field."""


def read_gains(path: str | Path, joint: str | None = None) -> tuple[str | None, dict[str, float]]:
    """(controller or None, gains) from a YAML file.

    Accepts `{gains: {name: value}}`, `{gains: {joint: {name: value}}}` (the best-gain
    YAML; `joint` picks one, or the only one) or a bare `{name: value}` mapping.
    """
    path = Path(path)
    data = load_yaml(path)  # ScenarioError (an InputError) names the file
    if not isinstance(data, dict):
        raise GainsFileError(f"{path}: expected a mapping")
    controller = data.get("controller")
    gains: Any = data.get("gains", data if controller is None else None)
    if not isinstance(gains, dict) or not gains:
        raise GainsFileError(f"{path}: gains: expected a mapping of gain names to numbers")
    if all(isinstance(v, dict) for v in gains.values()):
        if joint is not None and joint in gains:
            gains = gains[joint]
        elif len(gains) == 1:
            gains = next(iter(gains.values()))
        else:
            raise GainsFileError(
                f"{path}: gains: several joints ({', '.join(gains)}); the scenario's joint "
                f"{joint!r} is not among them"
            )
    values: dict[str, float] = {}
    for name, value in gains.items():
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise GainsFileError(f"{path}: gains.{name}: expected a number, got {value!r}")
        values[str(name)] = float(value)
    return (str(controller) if controller is not None else None), values
