"""The best-gain YAML (SPEC section 9) and its ros2_control form.

The file is self-contained: besides the gains it holds every scenario it was scored on,
so `gaintune simulate --gains best.yaml` re-simulates them and reproduces the metrics
written here (floats are written with full precision).
"""

from __future__ import annotations

import datetime as dt
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from sim.controllers import get_controller
from sim.errors import InputError
from sim.objective import ObjectiveWeights
from sim.scenario import Scenario, ScenarioError, load_yaml, scenario_from_mapping
from tuner.loop import TuneResult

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
    robots = list(dict.fromkeys(sc.robot for sc in spec.scenarios))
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
        "provenance": {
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
        },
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
    if result.pareto:
        document["pareto_front"] = result.pareto
    return document


def joint_gains(result: TuneResult) -> dict[str, dict[str, float]]:
    """Gains per joint: the tuned ones on every joint they drive (in arm mode every moving
    joint without `fixed_gains`), and the fixed ones where a scenario holds them."""
    from sim.robot import joint_name, load_model

    controller = get_controller(result.spec.controller)
    gains: dict[str, dict[str, float]] = {}
    for sc in result.spec.scenarios:
        if sc.mode != "arm":
            gains.setdefault(joint_name(sc.robot, sc.joint), dict(result.best_gains))
            continue
        model, _ = load_model(sc.robot)
        moving = sc.joints or [str(model.names[j]) for j in range(1, model.njoints)]
        for name in moving:
            fixed = sc.fixed_gains.get(name)
            values = {**controller.defaults(), **fixed} if fixed else dict(result.best_gains)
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
    document = load_yaml(path)  # ScenarioError (an InputError) names the file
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


def ros2_control_document(
    best: BestGains, node: str = "joint_trajectory_controller"
) -> dict[str, Any]:
    """The ros2_control parameter shape of PID gains (joint_trajectory_controller's gains)."""
    if best.controller != "pid":
        raise ExportError(
            f"ros2_control has no standard parameters for {best.controller.upper()} gains; "
            "use the native YAML"
        )
    gains = {}
    for joint, g in best.gains.items():
        clamp = float(g["i_clamp_nm"])
        gains[joint] = {
            "p": float(g["kp"]),
            "i": float(g["ki"]),
            "d": float(g["kd"]),
            "i_clamp_max": clamp,
            "i_clamp_min": -clamp,
        }
    return {node: {"ros__parameters": {"joints": list(best.gains), "gains": gains}}}
