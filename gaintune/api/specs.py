"""From a job request to the tuner's TuneSpec: validation, study lookup, budget limit."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from gaintune.api.inline import check_expansion, check_inline
from gaintune.api.robots import RobotStore, is_robot_id
from gaintune.api.schemas import JobCreate
from gaintune.sim.controllers import get_controller
from gaintune.sim.errors import InputError
from gaintune.sim.runner import check_initial_state, check_scenario
from gaintune.sim.scenario import load_yaml
from gaintune.tuner.budget import FORMULA, job_cost
from gaintune.tuner.optimizers import DEFAULT_OPTIMIZER, get_optimizer
from gaintune.tuner.spec import TuneSpec
from gaintune.tuner.study import study_from_mapping


class BudgetError(InputError):
    """The job would simulate more than the configured maximum."""


def study_path(name: str, studies_dir: Path) -> Path:
    """studies/<name>.yaml, refusing anything that leaves the studies folder."""
    root = studies_dir.resolve()
    unknown = InputError(f"study: unknown study {name[:200]!r}; see GET /scenarios for the list")
    try:
        path = (root / f"{name}.yaml").resolve()
        if not path.is_relative_to(root) or not path.is_file():
            raise unknown
    except (OSError, ValueError):  # a name too long for the file system, a NUL byte
        raise unknown from None
    return path


def _inline(entries: list[dict[str, Any]], key: str) -> list[dict[str, Any]]:
    """Inline scenarios name no file on the server and stay within the sizes
    (`api.inline`), checked before anything is built."""
    check_inline(entries, key)
    check_expansion(entries, key)
    return entries


def robot_of(name: str, robots: RobotStore | None) -> str | dict[str, str]:
    """A request's `robot`: an example-robot-data name as is, an uploaded robot's id as
    its materialised URDF with the sha256 pinned."""
    if robots is None or not is_robot_id(name):
        return name
    return {"urdf": str(robots.urdf_file(name)), "sha256": name}


def build_spec(request: JobCreate, studies_dir: Path, robots: RobotStore | None = None) -> TuneSpec:
    """The TuneSpec a request describes; InputError naming the field if it is invalid.
    `robots` resolves a request's uploaded robot."""
    _check_options(request)
    data, source, base = _study_data(request, studies_dir, robots)
    _apply_overrides(data, request)
    study = study_from_mapping(data, source, base)
    for i, defined in enumerate(study.scenarios):
        try:
            check_scenario(defined)
        except InputError as e:
            raise InputError(f"scenarios.{i}: {e}") from None
    spec = study.tune_spec(
        request.controller,
        optimizer=request.optimizer,
        iterations=request.iterations,
        particles=request.particles,
        seed=request.seed,
    )
    if request.options is not None and request.optimizer is None:
        spec = TuneSpec(**{**spec.__dict__, "options": request.options})
    # a running start its controller cannot take, before the job is queued (the margins'
    # base scenarios are the entries of `scenarios`, unvaried)
    controller = get_controller(spec.controller)
    for where, scenarios in (("scenarios", spec.scenarios), ("validation", spec.validation)):
        for i, scenario in enumerate(scenarios):
            try:
                check_initial_state(scenario, controller)
            except InputError as e:
                raise InputError(f"{where}.{i}: {e}") from None
    return spec


def _check_options(request: JobCreate) -> None:
    """The request's optimiser options are ones its optimiser has, and not `storage`."""
    if request.options:
        engine = get_optimizer(request.optimizer or DEFAULT_OPTIMIZER)
        unknown = sorted(set(request.options) - set(engine.OPTIONS))
        if unknown:
            raise InputError(
                f"options: {engine.name} has no option(s) {', '.join(unknown)}; "
                f"options: {', '.join(engine.OPTIONS)}"
            )
    if request.options and "storage" in request.options:
        raise InputError(
            "options.storage: not allowed through the API (the service stores every job itself)"
        )


def _study_data(
    request: JobCreate, studies_dir: Path, robots: RobotStore | None
) -> tuple[dict[str, Any], str, Path]:
    """The study mapping the request starts from (its study file, or its inline
    scenarios), with its robot and controller; and where it came from (source, folder)."""
    if request.study is not None:
        path = study_path(request.study, studies_dir)
        data: dict[str, Any] = dict(load_yaml(path))
        source, base = f"study {request.study}", path.parent
    else:
        scenarios = _inline(request.scenarios or [], "scenarios")
        data, source, base = {"scenarios": scenarios}, "request", studies_dir
    if request.robot is not None:
        data["robot"] = robot_of(request.robot, robots)
    data["controllers"] = [request.controller]
    return data, source, base


def _apply_overrides(data: dict[str, Any], request: JobCreate) -> None:
    """Write the request's objective, constraints, validation, search space and
    optimiser over the study's, in `data`."""
    if request.weights is not None or request.aggregate is not None:
        objective = dict(data.get("objective") or {})
        if request.weights is not None:
            given = request.weights.model_dump(exclude_none=True)
            objective["weights"] = {**(objective.get("weights") or {}), **given}
        if request.aggregate is not None:
            objective["aggregate"] = request.aggregate
        data["objective"] = objective
    if request.cvar_fraction is not None:
        data["objective"] = {
            **(data.get("objective") or {}),
            "cvar_fraction": request.cvar_fraction,
        }
    for name in ("constraints", "survival", "robustness", "strategy"):
        if getattr(request, name) is not None:
            data[name] = getattr(request, name)
    if request.validation is not None:
        data["validation"] = _inline(request.validation, "validation")
    if request.search_space is not None:
        data["search_space"] = {
            request.controller: {
                k: v.model_dump(exclude_none=True) for k, v in request.search_space.items()
            }
        }
    if request.optimizer is not None and request.options is not None:
        data["optimizer"] = {
            **(data.get("optimizer") or {}),
            "name": request.optimizer,
            "options": request.options,
        }


def check_budget(spec: TuneSpec, max_job_steps: int) -> None:
    """Refuse a job that would simulate more than `max_job_steps` physics steps."""
    cost = job_cost(spec)
    if cost.total > max_job_steps:
        raise BudgetError(
            f"budget: {cost.describe()} is above the limit GAINTUNE_MAX_JOB_STEPS = "
            f"{max_job_steps:.3e} ({FORMULA}); use fewer particles, iterations, scenarios "
            "or shorter, slower ones"
        )
