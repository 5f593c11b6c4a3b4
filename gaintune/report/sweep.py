"""The cases that sweep one scenario field (mismatch, noise, delay): every controller's
metrics at each value of the study's `sweep`."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from gaintune.report.case import Context
from gaintune.sim.errors import InputError
from gaintune.sim.scenario import Scenario


@dataclass
class SweepPoint:
    value: float
    metrics: dict[str, dict[str, Any]]  # controller -> metrics (JSON keys)


def swept(scenario: Scenario, field_name: str, value: float) -> Scenario:
    if field_name == "inertia_mismatch":
        return scenario.replace(name=f"{scenario.name}@{value:g}", inertia_mismatch=value)
    if field_name == "control_delay_steps":
        if value != int(value):
            raise InputError(f"sweep.values: control_delay_steps takes whole steps, got {value}")
        return scenario.replace(
            name=f"{scenario.name}@{value:g}steps", control_delay_steps=int(value)
        )
    key = field_name.split(".", 1)[1]
    noise = {**(scenario.noise.model_dump() if scenario.noise else {}), key: value}
    return scenario.replace(name=f"{scenario.name}@{value:g}dB", noise=noise)


def sweep_points(ctx: Context) -> list[SweepPoint]:
    sweep = ctx.study.spec.sweep
    if sweep is None:
        raise InputError(f"{ctx.study.name}: this case needs a sweep: block")
    points = []
    for value in sweep.values:
        metrics: dict[str, dict[str, Any]] = {}
        for scenario in ctx.study.scenarios:
            for r in ctx.evaluate(swept(scenario, sweep.field, value)):
                metrics[r.controller] = r.sample()
        points.append(SweepPoint(value, metrics))
    return points


def sweep_entry(controller: str, points: list[SweepPoint]) -> dict[str, Any]:
    """A controller's figures over the sweep, value by value."""
    return {
        "values": [p.value for p in points],
        "max_steady_error_deg": [p.metrics[controller]["max_steady_error_deg"] for p in points],
        "chattering_nm": [p.metrics[controller]["chattering_nm"] for p in points],
        "success": [p.metrics[controller]["success"] for p in points],
    }
