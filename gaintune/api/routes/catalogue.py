"""What can be tuned: controllers with their gains, scenarios and studies with schemas."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter

from gaintune.api.deps import Reader, SettingsDep
from gaintune.api.schemas import ControllerPublic
from gaintune.sim.controllers import CONTROLLERS
from gaintune.sim.objective import ObjectiveWeights
from gaintune.sim.scenario import Scenario, load_yaml
from gaintune.tuner.optimizers import OPTIMIZERS, get_optimizer
from gaintune.tuner.study import study_names

router = APIRouter(tags=["catalogue"])


@router.get("/controllers", dependencies=[Reader])
def list_controllers() -> list[ControllerPublic]:
    """Every controller with its gain declarations (the default search space)."""
    return [
        ControllerPublic(
            name=spec.name,
            title=spec.title,
            gains=list(spec.gains),
        )
        for spec in CONTROLLERS.values()
    ]


@router.get("/scenarios", dependencies=[Reader])
def list_scenarios(settings: SettingsDep) -> dict[str, Any]:
    """Scenario files, study names for POST /jobs, the scenario schema, the optimisers
    with their options, and the objective's weights with their defaults."""
    root = settings.studies_dir
    scenarios = {}
    for path in sorted((root / "scenarios").glob("*.yaml")):
        scenarios[path.stem] = load_yaml(path)
    return {
        "scenarios": scenarios,
        "studies": study_names(root),
        "scenario_schema": Scenario.model_json_schema(),
        "optimizers": {name: dict(get_optimizer(name).OPTIONS) for name in OPTIMIZERS},
        "weights": dict(ObjectiveWeights().__dict__),
    }
