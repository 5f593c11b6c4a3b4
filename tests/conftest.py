"""Shared fixtures: small, deterministic scenarios on the UR5 elbow."""

from __future__ import annotations

from pathlib import Path

import pytest

from gaintune.sim.scenario import Scenario, load_scenario

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "studies" / "scenarios"
VERTICAL_HOME = [0.0, -1.5708, 0.0, 0.0, 0.0, 0.0]


@pytest.fixture
def nominal_step() -> Scenario:
    """The paper's nominal case as a single 1 rad step of 3 s."""
    return load_scenario(SCENARIOS / "paper_nominal_square.yaml").replace(duration_s=3.0)


@pytest.fixture
def quiet_step() -> Scenario:
    """A 1 rad step without noise, ideal actuator: the cleanest closed loop."""
    return Scenario(
        home=VERTICAL_HOME,
        duration_s=2.0,
        actuator="ideal",
        noise=None,
        reference={"kind": "step", "amplitude_rad": 0.5},
    )
