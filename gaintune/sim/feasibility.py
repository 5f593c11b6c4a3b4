"""Can the joint follow the reference at all? The torque the plant needs, before any control.

Along the reference, the link needs D q_d'' + G(q_d) + friction(q_d') + d1 (payload from
t2 on); at steady state the actuator delivers its DC gain times the command, so the
command needed is that over the DC gain (0.625 for the two-mass model). Where it exceeds
the torque limit, every controller saturates and no gains can track.

The friction and d1 part alone does not depend on the arm (the paper gives the joint's
friction, eq. (27), and d1, eq. (28)): if it already exceeds the limit times the DC gain,
the case is infeasible on the authors' arm too.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gaintune.sim.actuators import dc_gain
from gaintune.sim.plant import joint_plant_of
from gaintune.sim.scenario import Scenario


@dataclass(frozen=True, kw_only=True)
class TorqueBudget:
    peak_link_nm: float
    peak_command_nm: float
    peak_friction_and_d1_nm: float  # the arm-independent part of the link torque
    torque_limit_nm: float
    actuator_dc_gain: float  # times the scenario's actuator_gain
    time_above_limit_fraction: float

    @property
    def feasible(self) -> bool:
        return self.peak_command_nm <= self.torque_limit_nm


def torque_budget(scenario: Scenario) -> TorqueBudget:
    plant = joint_plant_of(scenario)
    inputs = plant.inputs
    ref = plant.reference
    steps = inputs.time_s.size
    substeps = scenario.physics_substeps
    loaded = (np.arange(steps) * substeps >= inputs.payload_step).astype(int)
    table_q = plant.gravity_start_rad + plant.gravity_step_rad * np.arange(
        plant.gravity_nm.shape[1]
    )
    gravity = np.where(
        loaded == 1,
        np.interp(ref.position, table_q, plant.gravity_nm[1], period=2 * np.pi),
        np.interp(ref.position, table_q, plant.gravity_nm[0], period=2 * np.pi),
    )
    coulomb, viscous = inputs.coulomb_nm[0], inputs.viscous_nm_s[0]
    friction = coulomb * np.sign(ref.velocity) + viscous * ref.velocity
    external = inputs.external_nm[0, ::substeps]
    link = plant.inertia_kgm2[loaded] * ref.acceleration + gravity + friction + external
    gain = dc_gain(inputs.actuator) * scenario.actuator_gain
    command = np.abs(link) / gain
    return TorqueBudget(
        peak_link_nm=float(np.max(np.abs(link))),
        peak_command_nm=float(np.max(command)),
        peak_friction_and_d1_nm=float(np.max(np.abs(friction + external))),
        torque_limit_nm=float(inputs.tau_max_nm[0]),
        actuator_dc_gain=gain,
        time_above_limit_fraction=float(np.mean(command > inputs.tau_max_nm[0])),
    )
