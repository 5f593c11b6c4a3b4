"""Every moving joint of an arm its own gains: joint by joint (one joint at a time, the
others holding theirs, the usual practice on real arms), or all at once in one search
space of joints x gains (`strategy: per_joint`, `tuner.space`), whose candidates are
(J, n_gains) gain sets that the arm simulates as given.

Joint k's run is an ordinary tuning run (`tuner.tuning`) on the study's arm scenarios
with `joint` set to it and `fixed_gains` holding every other moving joint at its gains
so far: the tuned gains of the joints before it, the defaults (with the study's fixed
values) of those after it. Its objective is joint k's response. The last run's scenarios
therefore hold every joint's final gains, and its best-gain document has one gain block
per joint (`tuner.best_gains.joint_gains`).

Checkpoints: the state of the joint in progress goes to the run's store with the
joints finished so far (`RunState.stage`), so a killed run resumes at that joint and
iteration and gives the result an uninterrupted run gives.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

from gaintune.sim.controllers import get_controller
from gaintune.sim.errors import InputError
from gaintune.sim.robot import joint_name, moving_joint_names
from gaintune.sim.scenario import Scenario
from gaintune.tuner.checkpoint import CheckpointStore, RunState, StageState
from gaintune.tuner.space import SearchSpace, search_space
from gaintune.tuner.spec import TuneSpec, arm_only

Gains = dict[str, float]


class StagedCheckpoint:
    """One joint's view of the run's store: it saves the joints finished before it
    with its own state, and loads only a state saved for it."""

    def __init__(self, inner: CheckpointStore, stage: StageState) -> None:
        self.inner, self.stage = inner, stage

    def save(self, state: RunState) -> None:
        self.inner.save(replace(state, stage=self.stage))

    def load(self) -> RunState | None:
        state = self.inner.load()
        if state is None or state.stage is None or state.stage.joint != self.stage.joint:
            return None
        return state


def per_joint_joints(scenarios: tuple[Scenario, ...]) -> tuple[str, ...]:
    """The joints of a per-joint space: every scenario moves the same joints (the arm's
    order) and holds none by `fixed_gains`."""
    arm_only(scenarios, "per_joint")
    lists = []
    for sc in scenarios:
        lists.append(tuple(moving_joint_names(sc.robot, sc.joints)))
        if sc.fixed_gains:
            raise InputError(
                f"strategy: per_joint tunes every moving joint; scenario {sc.name!r} holds "
                f"{', '.join(sc.fixed_gains)} by fixed_gains (use joint_by_joint, or drop them)"
            )
    if len(set(lists)) != 1:
        raise InputError("strategy: per_joint needs every scenario to move the same joints")
    return lists[0]


def pinned(sc: Scenario, joint: str, held: dict[str, Gains]) -> Scenario:
    """The scenario with `joint` tuned and every other joint in `held` at its gains."""
    fixed = {**sc.fixed_gains, **{name: g for name, g in held.items() if name != joint}}
    return sc.replace(joint=joint, fixed_gains=fixed)


def starting_gains(controller: str, overrides: Any) -> Gains:
    """The gains a joint holds before its turn: the declared defaults with the study's
    fixed values."""
    space = search_space(get_controller(controller), overrides)
    return space.gains_dict(space.base)


def held_run(spec: TuneSpec, held: dict[str, Gains], joint: str | None = None) -> TuneSpec:
    """The run with `joint` (or each scenario's own `joint`) simulated in every scenario,
    training, validation and margins alike, and the other joints held at `held`."""

    def at(scenarios: tuple[Scenario, ...]) -> tuple[Scenario, ...]:
        return tuple(pinned(sc, joint or joint_name(sc.robot, sc.joint), held) for sc in scenarios)

    return replace(
        spec,
        strategy="shared",
        scenarios=at(spec.scenarios),
        validation=at(spec.validation),
        robustness_scenarios=at(spec.robustness_scenarios),
    )


def space_of(spec: TuneSpec) -> SearchSpace:
    """The run's search space: one gain set, or per joint (`strategy: per_joint`)."""
    joints: tuple[str, ...] = ()
    if spec.strategy == "per_joint":
        joints = per_joint_joints(spec.scenarios)
    return search_space(get_controller(spec.controller), spec.search_space, joints)
