"""What can be tuned: controllers with their gains, scenarios and studies with schemas."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter
from pydantic import ValidationError

from gaintune.api.deps import Reader, SettingsDep
from gaintune.api.schemas import ControllerPublic, StudySettings
from gaintune.sim.controllers import CONTROLLERS
from gaintune.sim.objective import ObjectiveWeights
from gaintune.sim.scenario import Scenario, ScenarioError, load_yaml
from gaintune.tuner.optimizers import OPTIMIZERS, get_optimizer
from gaintune.tuner.study import study_documents
from gaintune.tuner.study_file import StudyFile

router = APIRouter(tags=["catalogue"])


@router.get("/controllers", dependencies=[Reader])
def list_controllers() -> list[ControllerPublic]:
    """Every controller with its gain declarations (the default search space)."""
    return [
        ControllerPublic(
            name=spec.name,
            title=spec.title,
            gains=list(spec.gains),
            ros2_control=spec.control_toolbox,
        )
        for spec in CONTROLLERS.values()
    ]


def study_settings(document: Any) -> StudySettings | None:
    """The budget, optimiser, seed and weights a study file gives a job (None: the file
    does not validate; POST /jobs says why)."""
    try:
        study = StudyFile.model_validate(document)
    except (ValidationError, ScenarioError):
        return None
    return StudySettings(
        optimizer=study.optimizer.name,
        iterations=study.optimizer.iterations,
        particles=study.optimizer.particles,
        seed=study.seed,
        strategy=study.strategy,
        weights=study.objective.weights.model_dump(),
        controllers=study.controllers,
        robustness=study.robustness,
    )


@router.get("/scenarios", dependencies=[Reader])
def list_scenarios(settings: SettingsDep) -> dict[str, Any]:
    """Scenario files, study names for POST /jobs with the settings each gives a job
    (`study_settings`), the scenario schema, the optimisers with their options, and the
    objective's weights with their defaults."""
    root = settings.studies_dir
    scenarios = {}
    for path in sorted((root / "scenarios").glob("*.yaml")):
        scenarios[path.stem] = load_yaml(path)
    studies = study_documents(root)  # each file read once, for its name and its settings
    defaults = {name: study_settings(document) for name, document in studies.items()}
    return {
        "scenarios": scenarios,
        "studies": list(studies),
        "study_settings": {
            name: found.model_dump() for name, found in defaults.items() if found is not None
        },
        "scenario_schema": Scenario.model_json_schema(),
        "optimizers": {name: dict(get_optimizer(name).OPTIONS) for name in OPTIMIZERS},
        "weights": dict(ObjectiveWeights().__dict__),
    }
