"""Each record is declared once: the API serves the tuner's and the simulator's own records,
and the study file's validated forms agree field for field with the records they build."""

from __future__ import annotations

import dataclasses

from fastapi.testclient import TestClient

from gaintune.sim.controllers import CONTROLLERS
from gaintune.sim.objective import ObjectiveWeights
from gaintune.tuner.results import IterationRecord
from gaintune.tuner.study_file import SurvivalSpec, Weights
from gaintune.tuner.survival import Survival


def test_the_api_serves_the_controllers_own_gain_declarations(client: TestClient) -> None:
    served = {c["name"]: c["gains"] for c in client.get("/controllers").json()}
    assert served == {
        name: [dataclasses.asdict(gain) for gain in spec.gains]
        for name, spec in CONTROLLERS.items()
    }


def test_a_jobs_history_is_the_tuners_iteration_record(client: TestClient) -> None:
    schema = client.get("/openapi.json").json()["components"]["schemas"]
    history = schema["HistoryPublic"]["properties"]["data"]["items"]["$ref"]
    assert history.rsplit("/", 1)[-1] == "IterationRecord"
    fields = set(schema["IterationRecord"]["properties"])
    assert fields == {f.name for f in dataclasses.fields(IterationRecord)}


def test_the_study_files_forms_agree_with_the_records_they_build() -> None:
    """The study's pydantic forms add bounds to the fields of the records (weights >= 0,
    scales > 0): same names, same defaults."""
    for form, record in ((Weights, ObjectiveWeights), (SurvivalSpec, Survival)):
        defaults = {f.name: f.default for f in dataclasses.fields(record)}
        assert form().model_dump() == defaults, form.__name__
