"""A whole arm's reference log replayed in arm mode (`sim.arm`), under candidate plants.

Every joint's logged reference drives the base scenario's arm (pinocchio's dynamics,
every moving joint under its controller with the gains that ran), and the simulated
angles are compared with the logged ones. The candidates are the fitted parameters'
points in their unit box (`ident.parameters.Bounded`): each joint's Coulomb and viscous
friction and the arm's inertia scale (the scenario's `inertia_scale`: an armature of
(scale - 1) D_jj at home on every moving joint). Candidates that share an inertia scale
run as one batch, each sample on its own friction (`sim.arm.ArmPlant.with_friction`);
another inertia scale is another model, so another run (pinocchio's batched dynamics
take one model for the whole batch).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from gaintune.ident.arm.records import ArmReferenceLog
from gaintune.ident.gate import FitError
from gaintune.ident.parameters import Bounded
from gaintune.ident.searches import Candidate
from gaintune.sim.arm import SampleFriction, arm_plant_of, run_arm
from gaintune.sim.controllers import get_controller
from gaintune.sim.robot import home_angle, joint_limits
from gaintune.sim.runner import arm_gains
from gaintune.sim.scenario import Scenario, TableReference

# what `identify --arm --scenario` fits, each `--fit` name (per joint for friction)
ARM_FIT_NAMES = ("coulomb", "viscous", "inertia_scale")
DIVERGED_RAD = 10.0  # a diverged candidate's residual: large and finite, as `ident.fit`'s


@dataclass(frozen=True, kw_only=True)
class ArmParameter(Bounded):
    """One fitted value of the arm: a joint's friction (`joint` its index among the
    moving joints), or the arm's inertia scale (`joint` None)."""

    kind: str  # one of ARM_FIT_NAMES
    joint: int | None


def arm_parameters(
    base: Scenario, joints: tuple[str, ...], fit: Sequence[str]
) -> list[ArmParameter]:
    """The named parameters, friction bounded by each joint's torque limit as the joint
    fit bounds it (Coulomb up to half of it, viscous up to twice it per rad/s)."""
    unknown = [n for n in fit if n not in ARM_FIT_NAMES]
    if unknown or not fit:
        raise FitError(
            f"--fit: with --arm and --scenario, fit some of {', '.join(ARM_FIT_NAMES)} "
            f"(friction per joint, one inertia scale); not {', '.join(unknown) or 'nothing'}"
        )
    out: list[ArmParameter] = []
    for j, joint in enumerate(joints):
        tau = joint_limits(base.robot, joint, base.torque_limit_nm).torque_nm
        if "coulomb" in fit:
            name = f"coulomb.{joint}"
            out.append(ArmParameter(name, "Nm", 0.0, 0.5 * tau, log=False, kind="coulomb", joint=j))
        if "viscous" in fit:
            name = f"viscous.{joint}"
            out.append(
                ArmParameter(name, "Nm s/rad", 0.0, 2.0 * tau, log=False, kind="viscous", joint=j)
            )
    if "inertia_scale" in fit:
        out.append(
            ArmParameter("inertia_scale", "", 0.1, 10.0, log=True, kind="inertia_scale", joint=None)
        )
    return out


@dataclass(frozen=True)
class ArmPlantValues:
    """A candidate's plant: each moving joint's friction, and the inertia scale."""

    coulomb_nm: np.ndarray  # (J,)
    viscous_nm_s: np.ndarray  # (J,)
    inertia_scale: float


class ArmReplay:
    """The base arm scenario driven by the log's references, simulated under candidates."""

    def __init__(
        self,
        base: Scenario,
        log: ArmReferenceLog,
        controller: tuple[str, dict[str, float]],
        params: list[ArmParameter],
    ):
        if base.mode != "arm":
            raise FitError("mode: a whole-arm reference log is replayed in mode: arm")
        joints = arm_plant_of(base).joints
        if log.joints != joints:
            raise FitError(
                f"log: joints {', '.join(log.joints)}; the scenario moves {', '.join(joints)}"
            )
        references = {
            name: TableReference(
                position_rad=[
                    float(x)
                    for x in log.reference_rad[:, j] - home_angle(base.robot, base.home, name)
                ]
            ).model_dump()
            for j, name in enumerate(joints)
        }
        # the log's own noise is in q: the replay is noiseless, with no artificial d1
        self.scenario = base.replace(
            references=references,
            duration_s=log.samples * base.step_s,
            noise=None,
            external_disturbance=None,
        )
        plant = arm_plant_of(self.scenario)
        self.nominal = ArmPlantValues(
            np.array(plant.inputs.coulomb_nm, dtype=float),
            np.array(plant.inputs.viscous_nm_s, dtype=float),
            self.scenario.inertia_scale,
        )
        self.log, self.params = log, params
        self.controller, self.gains = controller
        self.evaluations = 0
        self.runs = 0

    def values(self, u: np.ndarray) -> ArmPlantValues:
        """The plant at a point of the unit box; parameters not fitted keep the base's."""
        coulomb, viscous = self.nominal.coulomb_nm.copy(), self.nominal.viscous_nm_s.copy()
        scale = self.nominal.inertia_scale
        for p, x in zip(self.params, u, strict=True):
            value = p.value(float(np.clip(x, 0.0, 1.0)))
            if p.kind == "coulomb":
                coulomb[p.joint] = value
            elif p.kind == "viscous":
                viscous[p.joint] = value
            else:
                scale = value
        return ArmPlantValues(coulomb, viscous, scale)

    def unit_start(self) -> np.ndarray:
        """The base scenario's values in the unit box: the model before calibration."""
        nominal = self.nominal
        read = {"coulomb": nominal.coulomb_nm, "viscous": nominal.viscous_nm_s}
        values = [
            nominal.inertia_scale if p.joint is None else float(read[p.kind][p.joint])
            for p in self.params
        ]
        return np.clip([p.unit_of(v) for p, v in zip(self.params, values, strict=True)], 0.0, 1.0)

    def simulate_many(self, plants: Sequence[ArmPlantValues]) -> list[np.ndarray]:
        """(N, J) angles of each plant along the log (NaN where it diverged): one arm-mode
        run per inertia scale, each sample on its own friction."""
        self.evaluations += len(plants)
        spec = get_controller(self.controller)
        out: list[np.ndarray] = [np.empty(0)] * len(plants)
        for scale in dict.fromkeys(p.inertia_scale for p in plants):
            members = [i for i, p in enumerate(plants) if p.inertia_scale == scale]
            scenario = self.scenario.model_copy(update={"inertia_scale": scale})
            friction = SampleFriction(
                np.stack([plants[i].coulomb_nm for i in members]),
                np.stack([plants[i].viscous_nm_s for i in members]),
            )
            fraction = scenario.friction.feedforward_fraction
            plant = arm_plant_of(scenario).with_friction(friction, fraction)
            matrix = np.repeat(spec.gain_matrix(self.gains), len(members), axis=0)
            gains = arm_gains(scenario, spec, matrix, plant.joints)
            recorded = np.arange(len(members))
            run = run_arm(plant, spec, gains, scenario, recorded=recorded)
            self.runs += 1
            assert run.error_rad is not None
            reference = np.stack([r.position for r in plant.inputs.references])  # (J, N)
            position = reference[:, None, :] - run.error_rad.astype(float)  # (J, b, N)
            for row, i in enumerate(members):
                angles = position[:, row, : self.log.samples].T
                out[i] = angles if run.fail_step[row] < 0 else np.full_like(angles, np.nan)
        return out

    def residuals(self, candidates: Sequence[Candidate]) -> list[np.ndarray]:
        """Each candidate's residual against the log, (N J,) time-major (sample t's
        joints at t J .. t J + J - 1); a diverged one large and finite, so least squares
        keeps going."""
        plants = [self.values(u) for u, _ in candidates]
        return [
            np.nan_to_num(q - self.log.position_rad, nan=DIVERGED_RAD).ravel()
            for q in self.simulate_many(plants)
        ]
