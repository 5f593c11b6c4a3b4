"""The plants of one joint-mode run, one row each: what may differ between its samples.

A batch whose samples each have their own plant as well as their own gains (the
candidates of an identification, the points of a sweep) runs in one call of the joint
kernel: each lane reads its plant's row (`sim.kernel.PLANT_LANES`, and its drive and
start in the work block, `sim.control_stage.SAMPLE_ROWS`). The fields that may differ
are `PLANT_FIELDS`: the plant's inertia error (`inertia_scale`, on D_jj of eq. (1)), its
friction of eq. (27) with the controllers' feedforward of it, the payload's mass and
frame (d2), the actuator's gain error, the command delay, the state the run starts
in (for a log of a running robot, whose start is fitted with the plant), and how wrong
the controllers' nominal inertia is (`inertia_mismatch`, the model mismatch). Everything
else (the reference, the noise, the disturbance d1, the actuator's dynamics of eq.
(26), the controllers' model, the time grid) is the run's, and the payload, where a
plant has one, is picked up at the same instant by all.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import cache
from typing import Any

import numpy as np

from gaintune.sim import robot
from gaintune.sim.actuators import actuator
from gaintune.sim.errors import InputError
from gaintune.sim.physics import link_coefficients
from gaintune.sim.plant import JointPlant, initial_state, rigid_body
from gaintune.sim.scenario import NEVER, Scenario

PLANT_FIELDS = (
    "inertia_scale",
    "friction",
    "payload",
    "actuator_gain",
    "control_delay_steps",
    "initial_state",
    "inertia_mismatch",  # what the controllers' model gets wrong: their D0 = D_jj / it
)


@dataclass(frozen=True, kw_only=True)
class PlantRows:
    """P joint plants of one run, a row each (`sim.plant.JointPlant`'s and
    `sim.plant.PlantInputs`' fields of the same names, per plant)."""

    inertia_kgm2: np.ndarray  # (P, 2) D_jj before, after the payload, inertia error added
    gravity_nm: np.ndarray  # (P, 2, table) G_j before, after the payload
    coulomb_nm: np.ndarray  # (P,) eq. (27)
    viscous_nm_s: np.ndarray  # (P,)
    inertia0_kgm2: np.ndarray  # (P,) the controllers' nominal D, mismatch applied
    ff_coulomb_nm: np.ndarray  # (P,) the controllers' friction feedforward
    ff_viscous_nm_s: np.ndarray  # (P,)
    actuator_gain: np.ndarray  # (P,) scale on the torque the actuator delivers
    delay_steps: np.ndarray  # (P,) int: control periods between command and actuator
    initial_rad: np.ndarray  # (P,) the state a run starts in: the joint's angle,
    initial_velocity_rad_s: np.ndarray  # its velocity,
    initial_command_nm: np.ndarray  # the controller's command (NaN: at rest)
    initial_x: np.ndarray  # (P, 2) and the actuator's states x1, x2
    payload_step: int  # the first physics step that carries a plant's payload

    @property
    def count(self) -> int:
        return int(self.coulomb_nm.size)

    def link(self, h_s: float) -> np.ndarray:
        """(P, 2, 5): each plant's `link_coefficients` before and after the payload."""
        return np.array(
            [
                [link_coefficients(d, float(viscous), h_s) for d in inertia]
                for inertia, viscous in zip(self.inertia_kgm2, self.viscous_nm_s, strict=True)
            ]
        )


def rows_of(plant: JointPlant) -> PlantRows:
    """The one row of a scenario's own plant."""
    inputs = plant.inputs
    return PlantRows(
        inertia_kgm2=plant.inertia_kgm2[None, :],
        gravity_nm=plant.gravity_nm[None, :, :],
        coulomb_nm=inputs.coulomb_nm[:1],
        viscous_nm_s=inputs.viscous_nm_s[:1],
        inertia0_kgm2=inputs.inertia0_kgm2[:1],
        ff_coulomb_nm=inputs.ff_coulomb_nm[:1],
        ff_viscous_nm_s=inputs.ff_viscous_nm_s[:1],
        actuator_gain=np.array([inputs.actuator_gain]),
        delay_steps=np.array([inputs.delay_steps], dtype=np.int64),
        initial_rad=inputs.initial_rad[:1],
        initial_velocity_rad_s=inputs.initial_velocity_rad_s[:1],
        initial_command_nm=inputs.initial_command_nm[:1],
        initial_x=np.array([[inputs.initial_x1[0], inputs.initial_x2[0]]]),
        payload_step=inputs.payload_step,
    )


@cache
def _defaults() -> dict[str, Any]:
    fields = Scenario.model_fields
    return {name: fields[name].get_default(call_default_factory=True) for name in PLANT_FIELDS}


def shared_scenario(scenario: Scenario) -> Scenario:
    """The scenario with every plant field at its default: what the plants of one run
    share (the run's `JointPlant` is this one's; its rows come from each plant's own)."""
    return scenario.model_copy(update=_defaults())


def plant_rows(scenarios: Sequence[Scenario]) -> PlantRows:
    """A row per scenario; InputError if they differ in anything but `PLANT_FIELDS`, or
    carry their payloads from different instants."""
    if not scenarios:
        raise InputError("plants: at least one scenario")
    first = scenarios[0]
    _check_shared(first, scenarios)
    home = robot.home_configuration(first.robot, first.home)
    index = robot.joint_index(first.robot, first.joint)
    model, _ = robot.load_model(first.robot)
    home_rad = home[model.joints[index + 1].idx_q]
    coefficients = actuator(first.actuator, first.step_s / first.physics_substeps)
    level = [first.reference.offset_rad]  # where a run at rest starts, relative to home
    starts = np.array([initial_state(sc, level, coefficients)[:, 0] for sc in scenarios])
    bodies = [rigid_body(sc, home) for sc in scenarios]
    friction = np.array(
        [
            robot.joint_drive(
                sc.robot, index, sc.friction.coulomb_nm, sc.friction.viscous_nm_s, None
            )[:2]
            for sc in scenarios
        ]
    )
    fraction = np.array([sc.friction.feedforward_fraction for sc in scenarios])
    return PlantRows(
        inertia_kgm2=np.array([body.inertia_kgm2 for body in bodies]),
        gravity_nm=np.array([body.gravity_nm for body in bodies]),
        coulomb_nm=friction[:, 0],
        viscous_nm_s=friction[:, 1],
        inertia0_kgm2=np.array(
            [
                body.nominal.inertia_kgm2 / sc.inertia_mismatch
                for body, sc in zip(bodies, scenarios, strict=True)
            ]
        ),
        ff_coulomb_nm=fraction * friction[:, 0],
        ff_viscous_nm_s=fraction * friction[:, 1],
        actuator_gain=np.array([sc.actuator_gain for sc in scenarios]),
        delay_steps=np.array([sc.control_delay_steps for sc in scenarios], dtype=np.int64),
        initial_rad=np.asarray([home_rad], dtype=float) + starts[:, 0],
        initial_velocity_rad_s=starts[:, 1],
        initial_command_nm=starts[:, 2],
        initial_x=starts[:, 3:],
        payload_step=_payload_step(scenarios),
    )


def _check_shared(first: Scenario, scenarios: Sequence[Scenario]) -> None:
    """InputError unless the scenarios differ only in their plants (and names: a matrix
    names each of its scenarios, and a name is not physics)."""
    shared = shared_scenario(first)
    for i, sc in enumerate(scenarios[1:], start=1):
        other = shared_scenario(sc).model_copy(update={"name": first.name})
        if other != shared:
            fields = [k for k, v in shared.__dict__.items() if other.__dict__.get(k) != v]
            raise InputError(
                f"plants: scenario {i} differs from the first in {', '.join(fields)}, not "
                f"only in the plant ({', '.join(PLANT_FIELDS)})"
            )


def _payload_step(scenarios: Sequence[Scenario]) -> int:
    steps = {sc.payload_physics_step for sc in scenarios if sc.payload is not None}
    if len(steps) > 1:
        raise InputError("plants: payload.t_s: one run's plants take up their payloads at once")
    return steps.pop() if steps else NEVER
