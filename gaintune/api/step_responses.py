"""The responses of a finished job's best gains, for the dashboard's charts.

They are simulated on demand, in the API process, from the job's best-gain YAML: the
scenarios it holds are the ones the gains were scored on (whatever the study files say
today), so a response's metrics equal the job's result. One run per scenario with one
gain set takes milliseconds once the kernels are loaded; the answer is thinned to at
most `max_points` samples per trace and kept in a small per-process cache, since a
finished job's gains never change.
"""

from __future__ import annotations

import threading
from collections import OrderedDict
from typing import Any, Literal

import numpy as np

from gaintune.api.schemas import ResponsesPublic, ScenarioResponse, Trace
from gaintune.sim.plant import command_torque_limit_nm
from gaintune.sim.robot import joint_name
from gaintune.sim.runner import SimResult, simulate
from gaintune.sim.scenario import robot_label, scenario_from_mapping
from gaintune.tuner.best_gains import BestGains, parse_best_gains

DEFAULT_MAX_POINTS = 2000
Role = Literal["training", "validation"]
CACHED_JOBS = 32


def thinned(n_samples: int, max_points: int) -> np.ndarray:
    """Evenly spaced sample indices, first and last included, at most `max_points`."""
    if n_samples <= max_points:
        return np.arange(n_samples)
    return np.unique(np.linspace(0, n_samples - 1, max_points).round().astype(np.int64))


def _values(array: np.ndarray) -> list[float | None]:
    return [float(v) if np.isfinite(v) else None for v in array]


def _trace(result: SimResult, keep: np.ndarray, joint: str | int) -> Trace:
    row = result.row(0)
    torque = result.torque_nm[row] if result.torque_nm is not None else np.full(keep.size, np.nan)
    return Trace(
        reference_rad=_values(result.reference_rad[keep]),
        position_rad=_values(result.position_rad[row][keep]),
        torque_nm=_values(torque[keep]),
        torque_limit_nm=command_torque_limit_nm(result.scenario, joint),
    )


def _scenario_response(
    best: BestGains, gains: dict[str, float], role: Role, scenario: Any, max_points: int
) -> ScenarioResponse:
    result = simulate(scenario, best.controller, gains, record=[0], weights=best.weights)
    keep = thinned(result.time_s.size, max_points)
    joints = None
    if result.joints:
        joints = {name: _trace(joint, keep, name) for name, joint in result.joints.items()}
    return ScenarioResponse(
        name=scenario.name,
        role=role,
        mode=scenario.mode,
        robot=robot_label(scenario.robot),
        joint=joint_name(scenario.robot, scenario.joint),
        time_s=[float(t) for t in result.time_s[keep]],
        trace=_trace(result, keep, scenario.joint),
        joints=joints,
        metrics=result.sample(0),
    )


def job_responses(
    job_id: str, gains_yaml: str, gains: dict[str, float], max_points: int
) -> ResponsesPublic:
    """Every training scenario of the job, then its held-out validation scenarios."""
    best = parse_best_gains(gains_yaml, f"job {job_id}: gains.yaml")
    held_out = (best.document.get("validation") or {}).get("definitions") or {}
    validation = [
        scenario_from_mapping(data, f"job {job_id}: validation.{name}")
        for name, data in held_out.items()
    ]
    scenarios = [
        _scenario_response(best, gains, "training", sc, max_points)
        for sc in best.scenarios.values()
    ] + [_scenario_response(best, gains, "validation", sc, max_points) for sc in validation]
    return ResponsesPublic(
        id=job_id,
        controller=best.controller,
        gains=gains,
        max_points=max_points,
        scenarios=scenarios,
    )


class ResponseCache:
    """The last `size` answers, by (job, max_points); safe across the route threads."""

    def __init__(self, size: int = CACHED_JOBS) -> None:
        self.size = size
        self._entries: OrderedDict[tuple[str, int], ResponsesPublic] = OrderedDict()
        self._lock = threading.Lock()

    def get(self, key: tuple[str, int]) -> ResponsesPublic | None:
        with self._lock:
            if key in self._entries:
                self._entries.move_to_end(key)
                return self._entries[key]
            return None

    def put(self, key: tuple[str, int], value: ResponsesPublic) -> None:
        with self._lock:
            self._entries[key] = value
            self._entries.move_to_end(key)
            while len(self._entries) > self.size:
                self._entries.popitem(last=False)

    def forget(self, job_id: str) -> None:
        with self._lock:
            for key in [k for k in self._entries if k[0] == job_id]:
                del self._entries[key]
