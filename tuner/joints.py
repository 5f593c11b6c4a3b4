"""Joint by joint: every moving joint of an arm its own gains, tuned one joint at a time
with the others holding theirs, the usual practice on real arms.

Joint k's run is an ordinary tuning run (`tuner.loop`) on the study's arm scenarios
with `joint` set to it and `fixed_gains` holding every other moving joint at its gains
so far: the tuned gains of the joints before it, the defaults (with the study's fixed
values) of those after it. Its objective is joint k's response. The last run's scenarios
therefore hold every joint's final gains, and its best-gain document has one gain block
per joint (`tuner.export.joint_gains`).

Checkpoints: the state of the joint in progress goes to the run's store with the
joints finished so far (`RunState.stage`), so a killed run resumes at that joint and
iteration and gives the result an uninterrupted run gives.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

from sim.controllers import get_controller
from sim.errors import InputError
from sim.robot import joint_name, load_model
from sim.scenario import Scenario
from tuner.checkpoint import CheckpointStore, RunState
from tuner.space import search_space

Gains = dict[str, float]


class StagedCheckpoint:
    """One joint's view of the run's store: it saves the joints finished before it
    with its own state, and loads only a state saved for it."""

    def __init__(self, inner: CheckpointStore, stage: dict[str, Any]) -> None:
        self.inner, self.stage = inner, stage

    def save(self, state: RunState) -> None:
        self.inner.save(replace(state, stage=self.stage))

    def load(self) -> RunState | None:
        state = self.inner.load()
        if state is None or (state.stage or {}).get("joint") != self.stage["joint"]:
            return None
        return state


def moving_joints(scenarios: tuple[Scenario, ...]) -> list[str]:
    """The joints a joint-by-joint run tunes, in the first scenario's order: moving in
    every scenario and not held by a scenario's own `fixed_gains`."""
    if any(sc.mode != "arm" for sc in scenarios):
        raise InputError("strategy: joint_by_joint tunes arm scenarios (mode: arm) only")
    per_scenario = []
    for sc in scenarios:
        model, _ = load_model(sc.robot)
        names = sc.joints or [str(model.names[j]) for j in range(1, model.njoints)]
        per_scenario.append([n for n in names if n not in sc.fixed_gains])
    order = [n for n in per_scenario[0] if all(n in other for other in per_scenario)]
    if not order:
        raise InputError("strategy: joint_by_joint: no joint moves in every scenario")
    return order


def pinned(sc: Scenario, joint: str, held: dict[str, Gains]) -> Scenario:
    """The scenario with `joint` tuned and every other joint in `held` at its gains."""
    fixed = {**sc.fixed_gains, **{name: g for name, g in held.items() if name != joint}}
    return sc.replace(joint=joint, fixed_gains=fixed)


def starting_gains(controller: str, overrides: Any) -> Gains:
    """The gains a joint holds before its turn: the declared defaults with the study's
    fixed values."""
    space = search_space(get_controller(controller), overrides)
    return space.gains_dict(space.base)


def joint_label(sc: Scenario, joint: str) -> str:
    return joint_name(sc.robot, joint)
