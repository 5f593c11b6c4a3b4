"""Study files: robot, joint, scenarios, controllers, optimiser, budget, objective, seed;
their form (the pydantic models) is `tuner.study_file`, their loading this module.

    name: quick
    robot: ur5                  # optional: applied to every scenario
    joint: elbow_joint          # optional: applied to every scenario
    scenarios:
      - ../scenarios/paper_nominal_square.yaml       # a file, relative to this one
      - file: ../scenarios/paper_nominal_sine.yaml   # a file with changes
        set: {duration_s: 4.0}
      - {name: short-step, reference: {kind: step}}  # inline
      - file: ../scenarios/paper_nominal_square.yaml # a matrix (`tuner.matrix`)
        set: {name: square-varied}
        vary: {inertia_mismatch: [0.5, 2.0], control_delay_steps: [0, 1]}
    validation:                 # scored on the best gains only, never optimised on
      - {name: held-out, control_delay_steps: 2}
    controllers: [pid, smc, ladrc, dosmc]
    optimizer: {name: pso, particles: 16, iterations: 10, options: {c1: 0.5}}
    objective: {weights: {rise_time: 1.0}, aggregate: cvar, cvar_fraction: 0.2}
    constraints: {delay_margin_steps: {min: 2}, saturated_fraction: {max: 0.05}}
    survival: {variation_factor: 3.0}   # when perturbed gains still work
    robustness: true            # measure the best gains' margins (the default)
    seed: 1
    search_space: {dosmc: {wo: {fixed: 200.0}}}

Validation errors name the file and the field.
"""

from __future__ import annotations

from collections import Counter
from importlib.resources import files
from pathlib import Path
from typing import Any

from pydantic import ValidationError

from gaintune.sim.controllers import CONTROLLERS
from gaintune.sim.errors import InputError, not_registered
from gaintune.sim.objective import ObjectiveWeights
from gaintune.sim.scenario import (
    Scenario,
    ScenarioError,
    format_validation_error,
    load_yaml,
    resolve_robot_paths,
    scenario_from_mapping,
)
from gaintune.tuner.constraints import constraint_list
from gaintune.tuner.matrix import MAX_MATRIX, Vary, expand, matrix_size
from gaintune.tuner.optimizers import OPTIMIZERS
from gaintune.tuner.spec import TuneSpec
from gaintune.tuner.study_file import ScenarioEntry, ScenarioFile, StudyFile
from gaintune.tuner.survival import Survival

# the studies that ship with the package (`gaintune studies` lists and copies them; the
# service names jobs' studies relative to it by default); in a checkout `studies/` links here
SHIPPED_STUDIES = Path(str(files("gaintune") / "studies"))


class StudyError(InputError):
    """A study file that does not validate; the message names the file and the field."""


class Study:
    """A validated study with its scenarios loaded."""

    def __init__(
        self,
        spec: StudyFile,
        scenarios: list[Scenario],
        path: Path | None,
        validation: list[Scenario] | None = None,
        bases: list[Scenario] | None = None,
    ) -> None:
        self.spec = spec
        self.scenarios = tuple(scenarios)
        self.validation = tuple(validation or [])
        # one scenario per entry, a matrix's unvaried base: where margins are measured
        self.bases = tuple(bases or scenarios)
        self.path = path
        self.name = spec.name or (path.stem if path else "study")

    def tune_spec(
        self,
        controller: str,
        *,
        optimizer: str | None = None,
        iterations: int | None = None,
        particles: int | None = None,
        seed: int | None = None,
    ) -> TuneSpec:
        """The run of one controller, with command-line overrides of the budget."""
        if controller not in CONTROLLERS:
            message = not_registered(controller, CONTROLLERS, kind="controllers")
            raise StudyError(f"controller: {message}")
        o = self.spec.optimizer
        name = optimizer or o.name
        if name not in OPTIMIZERS:
            raise StudyError(f"optimizer: {not_registered(name, OPTIMIZERS, kind='optimizers')}")
        options = o.options if name == o.name else {}
        if iterations is not None and iterations < 1:
            raise StudyError("iterations: must be at least 1")
        if particles is not None and particles < 1:
            raise StudyError("particles: must be at least 1")
        return TuneSpec(
            controller=controller,
            scenarios=self.scenarios,
            optimizer=name,
            options=options,
            particles=particles or o.particles,
            iterations=iterations or o.iterations,
            seed=self.spec.seed if seed is None else seed,
            weights=ObjectiveWeights(**self.spec.objective.weights.model_dump()),
            aggregate=self.spec.objective.aggregate,
            cvar_fraction=self.spec.objective.cvar_fraction,
            search_space=self.spec.search_space.get(controller, {}),
            constraints=constraint_list(self.spec.constraints),
            survival=Survival(**self.spec.survival.model_dump()),
            validation=self.validation,
            robustness=self.spec.robustness,
            robustness_scenarios=self.bases,
            executor=self.spec.executor.config(),
            strategy=self.spec.strategy,
        )


def study_from_mapping(data: Any, source: str, base_dir: Path) -> Study:
    if not isinstance(data, dict):
        raise StudyError(f"{source}: expected a mapping of study fields")
    try:
        spec = StudyFile.model_validate(data)
    except ValidationError as e:
        raise StudyError(format_validation_error(e, source)) from None
    entries = [*spec.scenarios, *spec.validation]
    expanded = sum(_entry_size(entry) for entry in entries)
    if expanded > MAX_MATRIX:  # counted before any is built
        raise StudyError(
            f"{source}: scenarios: {expanded} in all once expanded, above {MAX_MATRIX}"
        )
    bases: list[Scenario] = []
    scenarios = _scenario_list(
        spec.scenarios, "scenarios", spec=spec, source=source, base_dir=base_dir, bases=bases
    )
    validation = _scenario_list(
        spec.validation, "validation", spec=spec, source=source, base_dir=base_dir, bases=[]
    )
    names = [sc.name for sc in [*scenarios, *validation]]
    duplicates = sorted(n for n, count in Counter(names).items() if count > 1)
    if duplicates:
        raise StudyError(
            f"{source}: scenarios: names must be unique across scenarios and validation "
            f"({', '.join(duplicates)})"
        )
    if spec.strategy != "per_joint":  # a per-joint space is checked with its joints
        _check_search_space(spec, source)
    if spec.strategy != "shared":
        from gaintune.tuner.joints import per_joint_joints
        from gaintune.tuner.spec import moving_joints

        try:
            if spec.strategy == "joint_by_joint":
                moving_joints(tuple(scenarios))
            else:
                _check_search_space(spec, source, per_joint_joints(tuple(scenarios)))
        except InputError as e:
            raise StudyError(f"{source}: {e}") from None
    return Study(spec, scenarios, None, validation, bases)


def _entry_size(entry: ScenarioEntry) -> int:
    """The scenarios one entry expands to (its matrix's size, else 1)."""
    if isinstance(entry, ScenarioFile) and entry.vary is not None:
        return matrix_size({**(entry.vary.model_extra or {}), "sample": entry.vary.sample})
    if isinstance(entry, dict) and isinstance(entry.get("vary"), dict):
        return matrix_size(entry["vary"])
    return 1


def _scenario_list(
    entries: list[ScenarioEntry],
    key: str,
    *,
    spec: StudyFile,
    source: str,
    base_dir: Path,
    bases: list[Scenario],
) -> list[Scenario]:
    """The scenarios of a list of entries, `vary:` expanded; a draw's stream depends on
    the entry's position (validation entries count after the training ones). `bases`
    receives each entry's scenario before expansion."""
    offset = 0 if key == "scenarios" else len(spec.scenarios)
    out: list[Scenario] = []
    for i, entry in enumerate(entries):
        data, vary, label = entry_data(entry, f"{source}: {key}.{i}", base_dir)
        data.setdefault("name", f"{key}-{i}" if key != "scenarios" else f"scenario-{i}")
        if spec.robot is not None:
            data["robot"] = spec.robot
        if spec.joint is not None:
            data["joint"] = spec.joint
        data = resolve_robot_paths(data, base_dir)
        try:
            base = scenario_from_mapping(data, label)
            bases.append(base)
            if vary is None:
                out.append(base)
            else:
                out.extend(expand(data, vary, spec.seed, offset + i, label))
        except ScenarioError as e:
            raise StudyError(str(e)) from None
    return out


def entry_data(
    entry: ScenarioEntry, where: str, base_dir: Path
) -> tuple[dict[str, Any], Vary | None, str]:
    """(scenario fields, its `vary:` if any, the label errors name)."""
    if isinstance(entry, str):
        entry = ScenarioFile(file=entry)
    if isinstance(entry, dict):
        data = dict(entry)
        vary = data.pop("vary", None)
        try:
            return data, (None if vary is None else Vary.model_validate(vary)), where
        except ValidationError as e:
            raise StudyError(format_validation_error(e, f"{where}: vary")) from None
    path = (base_dir / entry.file).resolve()
    try:
        data = load_yaml(path)
    except ScenarioError as e:
        raise StudyError(f"{where}: {e}") from None
    if not isinstance(data, dict):
        raise StudyError(f"{where}: {path}: expected a mapping of scenario fields")
    data = resolve_robot_paths({**data, **entry.set}, path.parent)
    return data, entry.vary, f"{where} ({entry.file})"


def _check_search_space(spec: StudyFile, source: str, joints: tuple[str, ...] = ()) -> None:
    from gaintune.sim.controllers import GainError
    from gaintune.tuner.space import search_space

    for controller, overrides in spec.search_space.items():
        if controller not in CONTROLLERS:
            raise StudyError(
                f"{source}: search_space.{controller}: unknown controller; "
                f"controllers: {', '.join(CONTROLLERS)}"
            )
        try:
            search_space(CONTROLLERS[controller], overrides, joints)
        except GainError as e:
            raise StudyError(f"{source}: {e}") from None


def file_kind(data: Any) -> str:
    """What a YAML document is: "study", "scenario", "best-gain" or "other"."""
    if not isinstance(data, dict):
        return "other"
    if "scenarios" in data:
        return "study"
    if "format_version" in data:
        return "best-gain"
    return "scenario" if set(data) & set(Scenario.model_fields) else "other"


def study_documents(root: Path) -> dict[str, Any]:
    """The study files under `root`, read, by the names jobs give them: `examples/quick`
    for `root/examples/quick.yaml` (the scenario files beside them are not studies)."""
    documents = {
        path.relative_to(root).with_suffix("").as_posix(): load_yaml(path)
        for path in sorted(root.rglob("*.yaml"))
    }
    return {name: data for name, data in sorted(documents.items()) if file_kind(data) == "study"}


def study_names(root: Path) -> list[str]:
    """The studies under `root` as jobs name them (`study_documents`)."""
    return list(study_documents(root))


def load_study(path: str | Path) -> Study:
    """Read and validate a study file and the scenario files it names."""
    path = Path(path)
    if path.is_dir():
        raise StudyError(
            f"{path}: a folder; give one study file (`gaintune batch {path}` tunes every "
            "study in it)"
        )
    try:
        data = load_yaml(path)
    except ScenarioError as e:
        raise StudyError(str(e)) from None
    kind = file_kind(data)
    if kind in ("scenario", "best-gain"):
        raise StudyError(
            f"{path}: this is a {kind} file, not a study (a study lists its `scenarios:`, "
            "e.g. studies/examples/quick.yaml)"
        )
    study = study_from_mapping(data, str(path), path.parent)
    return Study(study.spec, list(study.scenarios), path, list(study.validation), list(study.bases))
