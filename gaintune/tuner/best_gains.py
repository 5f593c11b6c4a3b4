"""The best-gain YAML (SPEC section 9) and plain gain files (`tuner.ros2_control`
writes the ros2_control form).

The file is self-contained: besides the gains it holds every scenario it was scored on,
so `gaintune simulate --gains best.yaml` re-simulates them and reproduces the metrics
written here (floats are written with full precision).
"""

from __future__ import annotations

import datetime as dt
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import yaml

from gaintune.sim.controllers import get_controller
from gaintune.sim.errors import InputError
from gaintune.sim.objective import ObjectiveWeights
from gaintune.sim.scenario import Scenario, ScenarioError, load_yaml, scenario_from_mapping
from gaintune.tuner.results import TuneResult

FORMAT_VERSION = 1


def package_version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("gaintune")
    except PackageNotFoundError:
        return "0.0.0+unknown"


class ExportError(InputError):
    """A best-gain file that cannot be read or converted; the message says why."""


def best_gain_document(result: TuneResult, study: str | None = None) -> dict[str, Any]:
    spec = result.spec
    controller = get_controller(spec.controller)
    per_joint = joint_gains(result)
    joints = list(per_joint)
    robots = _robots(spec.scenarios)
    document: dict[str, Any] = {
        "format_version": FORMAT_VERSION,
        "controller": controller.name,
        "robot": robots[0] if len(robots) == 1 else robots,
        "joints": joints,
        "gains": per_joint,
        "units": {g.name: g.unit for g in controller.gains},
        "tuned": result.space.names,
        "objective": float(result.best_objective),
        "aggregate": spec.aggregate,
        "weights": dict(spec.weights.__dict__),
        "scenarios": {
            sc.name: {
                "metrics": result.scenario_metrics[sc.name],
                "definition": sc.model_dump(mode="json"),
            }
            for sc in spec.scenarios
        },
        "provenance": _provenance(result, study),
        "history": [
            {
                "iteration": h.iteration,
                "best_objective": h.best_objective,
                "mean_objective": h.mean_objective,
                "failed": h.failed,
            }
            for h in result.history
        ],
    }
    _add_sections(document, result)
    return document


def _robots(scenarios: Sequence[Scenario]) -> list[Any]:
    """The scenarios' robots, a name or a URDF's mapping, once each in order."""
    robots: list[Any] = []
    for sc in scenarios:
        dumped = sc.model_dump(mode="json")["robot"]
        if dumped not in robots:
            robots.append(dumped)
    return robots


def _provenance(result: TuneResult, study: str | None) -> dict[str, Any]:
    """How the gains were found: the optimiser, its budget, the package, the scenarios."""
    spec = result.spec
    return {
        "optimizer": spec.optimizer,
        "options": {k: v for k, v in spec.options.items() if k != "storage"},
        "seed": spec.seed,
        "particles": spec.particles,
        "iterations": spec.iterations,
        "iterations_done": result.iterations_done,
        "stopped_early": result.stopped_early,
        "package": "gaintune",
        "package_version": package_version(),
        "scenario_hash": spec.scenario_hash(),
        "study": study,
        "created": dt.datetime.now(dt.UTC).isoformat(timespec="seconds"),
    }


def _add_sections(document: dict[str, Any], result: TuneResult) -> None:
    """The sections a run has only sometimes: constraints, validation, margins, the
    Pareto front and a joint-wise strategy."""
    spec = result.spec
    if result.constraints is not None:
        document["constraints"] = {
            "bounds": {c.name: {"min": c.low, "max": c.high} for c in spec.constraints},
            **asdict(result.constraints),
        }
    if result.validation is not None:
        document["validation"] = {
            **asdict(result.validation),
            "definitions": {sc.name: sc.model_dump(mode="json") for sc in spec.validation},
        }
    if result.robustness is not None:
        document["robustness"] = {
            "survival": dict(spec.survival.__dict__),
            "scenarios": result.robustness,
        }
    if result.pareto:
        document["pareto_front"] = result.pareto
    if result.space.joints:
        document["strategy"] = "per_joint"  # one search space of joints x gains
    elif result.joint_results is not None:
        # each joint's own run, in tuning order; `gains` holds every joint's final gains
        document["strategy"] = "joint_by_joint"
        document["joint_by_joint"] = {j: asdict(r) for j, r in result.joint_results.items()}


def joint_gains(result: TuneResult) -> dict[str, dict[str, float]]:
    """Gains per joint: the tuned ones on every joint they drive (in arm mode every moving
    joint without `fixed_gains`), and the fixed ones where a scenario holds them."""
    from gaintune.sim.robot import joint_name, moving_joint_names

    controller = get_controller(result.spec.controller)
    own = {j: r.best_gains for j, r in (result.joint_results or {}).items()}
    gains: dict[str, dict[str, float]] = {}
    for sc in result.spec.scenarios:
        if sc.mode != "arm":
            gains.setdefault(joint_name(sc.robot, sc.joint), dict(result.best_gains))
            continue
        for name in moving_joint_names(sc.robot, sc.joints):
            fixed = sc.fixed_gains.get(name)
            values = {**controller.defaults(), **fixed} if fixed else dict(result.best_gains)
            if name in own:  # joint by joint, or per joint: the joint's own
                values = dict(own[name])
            gains.setdefault(name, {k: float(v) for k, v in values.items()})
    return gains


def write_best_gains(result: TuneResult, path: str | Path, study: str | None = None) -> Path:
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(dump_yaml(best_gain_document(result, study)))
    return out


def dump_yaml(document: dict[str, Any]) -> str:
    return yaml.safe_dump(document, sort_keys=False, default_flow_style=False, width=100)


@dataclass(frozen=True)
class BestGains:
    controller: str
    gains: dict[str, dict[str, float]]  # per joint
    scenarios: dict[str, Scenario]
    metrics: dict[str, dict[str, Any]]
    document: dict[str, Any]

    @property
    def weights(self) -> ObjectiveWeights:
        """The objective weights the metrics' `objective` values were scored with."""
        try:
            return ObjectiveWeights(**(self.document.get("weights") or {}))
        except TypeError as e:
            raise ExportError(f"weights: {e}") from None

    def joint_gains(self, joint: str | None = None) -> dict[str, float]:
        if joint is not None and joint in self.gains:
            return self.gains[joint]
        return next(iter(self.gains.values()))


def read_best_gains(path: str | Path) -> BestGains:
    """Load a best-gain YAML written by `write_best_gains`."""
    path = Path(path)
    return best_gains_of(load_yaml(path), str(path))  # ScenarioError names the file


def parse_best_gains(text: str, source: str) -> BestGains:
    """A best-gain YAML held as text (the service keeps each job's as a column)."""
    try:
        document = yaml.safe_load(text)
    except yaml.YAMLError as e:
        raise ExportError(f"{source}: not valid YAML: {e}") from None
    return best_gains_of(document, source)


def best_gains_of(document: Any, path: str) -> BestGains:
    """A best-gain document, checked: its version, its scenarios' definitions."""
    if not isinstance(document, dict) or "controller" not in document:
        raise ExportError(f"{path}: not a best-gain file (no controller)")
    version = document.get("format_version")
    if version != FORMAT_VERSION:
        raise ExportError(
            f"{path}: format_version {version!r}; this gaintune reads {FORMAT_VERSION}"
        )
    scenarios = {}
    for name, entry in (document.get("scenarios") or {}).items():
        try:
            scenarios[name] = scenario_from_mapping(
                entry.get("definition"), f"{path}: scenarios.{name}"
            )
        except (ScenarioError, AttributeError) as e:
            raise ExportError(str(e)) from None
    metrics = {name: entry.get("metrics", {}) for name, entry in document["scenarios"].items()}
    return BestGains(str(document["controller"]), document["gains"], scenarios, metrics, document)


# what `gaintune export --format` writes: the best-gain YAML itself, or ros2_control's
NATIVE, ROS2_CONTROL = "native", "ros2_control"
EXPORT_FORMATS = (NATIVE, ROS2_CONTROL)


# -- plain gain files ----------------------------------------------------------------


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
