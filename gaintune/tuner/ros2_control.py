"""A best-gain file as a ros2_control parameter file that loads: the controller manager's
entry (the controller's type and the update rate the gains were tuned at), and the
controller's own parameters, under the names each ROS 2 distribution's
joint_trajectory_controller (or pid_controller) declares.

Only gains of control_toolbox's PID law (`ros2_pid`) export: any other law's gains,
written under control_toolbox's names, would be deployed for a law they were not tuned
for, so they are refused, saying which controller to tune instead.

Written against the parameter definitions of ros2_controllers
(`joint_trajectory_controller/src/joint_trajectory_controller_parameters.yaml`): jazzy
4.42 and kilted 5.17 take control_toolbox's PID with output clamps and anti-windup
strategies (`ros2_pid`'s law, control_toolbox 6.x); humble 2.54's has neither, so it is
refused. `tests/test_ros2_control.py` checks every name and type written against those
definitions.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from gaintune.sim.controllers import CONTROLLERS, pid
from gaintune.sim.scenario import Scenario
from gaintune.tuner.best_gains import BestGains, ExportError

if TYPE_CHECKING:  # the plants (pinocchio) load only when an export needs them
    from gaintune.sim.plant import PlantInputs

ROS2_NODES = ("joint_trajectory_controller", "pid_controller")
# the controllers whose law is control_toolbox's PID (their declaration says so): the
# only ones whose gains mean on the robot what they meant in the simulation
ROS2_CONTROLLERS = tuple(name for name, spec in CONTROLLERS.items() if spec.control_toolbox)
# what a refused law has that control_toolbox's PID has not (the others are not PIDs)
LAW_DIFFERENCES = {pid.SPEC.name: "a filtered derivative and friction feedforward"}
ROS_DISTROS = ("jazzy", "kilted", "humble")
CONTROLLER_TYPES = {
    "joint_trajectory_controller": "joint_trajectory_controller/JointTrajectoryController",
    "pid_controller": "pid_controller/PidController",
}
# the JTC's default: a joint slower than this at the end of a trajectory counts as stopped
STOPPED_VELOCITY_TOLERANCE_RAD_S = 0.01


class NotControlToolboxError(ExportError):
    """Gains of a law that control_toolbox's PID does not run: written under its names they
    would be deployed for another law. `instead` is the controller to tune."""

    def __init__(self, controller: str) -> None:
        self.controller = controller
        self.instead = ROS2_CONTROLLERS[0]
        difference = LAW_DIFFERENCES.get(controller)
        law = f" ({difference})" if difference else ""
        super().__init__(
            f"{controller} gains do not export to ros2_control: {controller}'s law{law} is not "
            f"control_toolbox's PID, which ros2_control runs; tune {self.instead} instead"
        )


def ros2_control_document(
    best: BestGains, node: str = "joint_trajectory_controller", distro: str = "jazzy"
) -> dict[str, Any]:
    """The parameter file: `controller_manager`'s entry for `node` (its type, the update
    rate), then `node`'s parameters: the joints, effort command, position and velocity
    state, the gains per joint and, for joint_trajectory_controller, the tolerances.

    Only gains of control_toolbox's own law (`ros2_pid`) export: every parameter is
    written under control_toolbox's name, u_clamp is the joint's command limit in the
    scenarios the gains were scored on and the integral clamp the one in effect within
    it. Other gains raise `NotControlToolboxError`, a node or distro that cannot take
    them `ExportError`."""
    if best.controller not in ROS2_CONTROLLERS:
        raise NotControlToolboxError(best.controller)
    if node not in ROS2_NODES:
        raise ExportError(f"--node: {node!r}; use {' or '.join(ROS2_NODES)}")
    if distro not in ROS_DISTROS:
        raise ExportError(f"--ros-distro: {distro!r}; use {', '.join(ROS_DISTROS)}")
    if distro == "humble":
        raise ExportError(
            "--ros-distro humble: its control_toolbox PID has no output clamp and no "
            "anti-windup strategy, and it has no pid_controller; export ros2_pid gains for "
            "jazzy or kilted"
        )
    joints = list(best.gains)
    limits = command_limits(best.scenarios.values())
    gains = {joint: ros2_pid_parameters(g, limits.get(joint)) for joint, g in best.gains.items()}
    if node == "pid_controller":
        parameters: dict[str, Any] = {
            "dof_names": joints,
            "command_interface": "effort",
            "reference_and_state_interfaces": ["position", "velocity"],
            "gains": gains,
        }
    else:
        parameters = {
            "joints": joints,
            "command_interfaces": ["effort"],
            "state_interfaces": ["position", "velocity"],
            "gains": gains,
            "constraints": trajectory_constraints(best.scenarios.values(), joints),
        }
    manager = {
        "update_rate": update_rate_hz(best.scenarios.values()),
        node: {"type": CONTROLLER_TYPES[node]},
    }
    return {
        "controller_manager": {"ros__parameters": manager},
        node: {"ros__parameters": parameters},
    }


def ros2_pid_parameters(g: dict[str, float], u_clamp_nm: float | None) -> dict[str, Any]:
    """One joint's control_toolbox parameters. The integral clamp is the one in effect
    (`sim.controllers.ros2_pid`): within the command limit, so that a clamp given or
    tuned above the joint's limit never reaches the file, and the file runs as simulated."""
    from gaintune.sim.controllers.ros2_pid import STRATEGIES

    if u_clamp_nm is None:
        raise ExportError("gains: a joint without a scenario gives no command limit (u_clamp)")
    return {
        "p": float(g["p"]),
        "i": float(g["i"]),
        "d": float(g["d"]),
        "i_clamp_max": min(float(g["i_clamp_max"]), u_clamp_nm),
        "i_clamp_min": max(float(g["i_clamp_min"]), -u_clamp_nm),
        "u_clamp_max": u_clamp_nm,
        "u_clamp_min": -u_clamp_nm,
        "antiwindup_strategy": STRATEGIES[int(g["antiwindup_strategy"])],
        "tracking_time_constant": float(g["tracking_time_constant"]),
        "error_deadband": float(g["error_deadband"]),
    }


def update_rate_hz(scenarios: Any) -> int:
    """The controller manager's rate: the control rate the gains were tuned at (the
    discrete laws' gains hold at that rate only)."""
    rates = {round(1.0 / sc.step_s) for sc in scenarios}
    if len(rates) != 1:
        raise ExportError(f"scenarios: tuned at several control rates ({sorted(rates)} Hz)")
    return int(rates.pop())


def trajectory_constraints(scenarios: Any, joints: list[str]) -> dict[str, Any]:
    """The JTC's tolerances from the scenarios the gains were scored on: along the path
    the error bound past which the simulation counts a run as failed, at the goal the
    band its settling was measured in: a trajectory's goal tolerance, else the settling
    band of the reference's largest move; the tightest over the scenarios. goal_time 0
    leaves the goal's time unchecked."""
    along: dict[str, float] = {}
    goal: dict[str, float] = {}
    for sc in scenarios:
        for joint, reference in _references(sc).items():
            along[joint] = min(along.get(joint, np.inf), sc.metrics.divergence_error_rad)
            band = _goal_band(reference, sc.metrics.settling_band)
            if band > 0.0:
                goal[joint] = min(goal.get(joint, np.inf), band)
    constraints: dict[str, Any] = {
        "stopped_velocity_tolerance": STOPPED_VELOCITY_TOLERANCE_RAD_S,
        "goal_time": 0.0,
    }
    for joint in joints:
        constraints[joint] = {
            "trajectory": _readable(along.get(joint, 0.0)),
            "goal": _readable(goal.get(joint, 0.0)),
        }
    return constraints


def _readable(tolerance_rad: float) -> float:
    """A tolerance to 12 significant digits: the settling band times a move is the
    product's rounding away from the number a user wrote (0.0010000000000000009)."""
    return float(f"{tolerance_rad:.12g}")


def _references(sc: Scenario) -> dict[str, Any]:
    """Each moving joint's reference (`sim.signals.Reference`)."""
    inputs = _plant_inputs(sc)
    return dict(zip(inputs.joints, inputs.references, strict=True))


def _goal_band(reference: Any, settling_band: float) -> float:
    """The band (rad) the reference's goal was scored in: a trajectory's goal tolerance,
    else the settling band times its largest move (`sim.tracking`, `sim.metrics`)."""
    if reference.goal is not None:
        return float(reference.goal.tolerance_rad)
    return settling_band * _largest_move(reference)


def _largest_move(reference: Any) -> float:
    """The reference's largest move (rad): its largest step (a step at t = 0 included),
    or the span of a smooth reference."""
    if reference.edges:
        return max(abs(after - before) for _, _, before, after in reference.edges)
    return float(np.ptp(reference.position))


def command_limits(scenarios: Any) -> dict[str, float]:
    """The command limit (Nm) of every moving joint of the scenarios, as their plants
    simulate it (`sim.plant.plant_inputs`: the torque limit, or the link's rated torque
    over the actuator's DC gain); the smallest where scenarios differ."""
    limits: dict[str, float] = {}
    for sc in scenarios:
        inputs = _plant_inputs(sc)
        for name, limit in zip(inputs.joints, inputs.tau_max_nm, strict=True):
            limits[name] = min(limits.get(name, np.inf), float(limit))
    return limits


def _plant_inputs(sc: Scenario) -> PlantInputs:
    """The scenario's plant inputs in its own mode (both plants are cached per process)."""
    from gaintune.sim.arm import arm_plant_of
    from gaintune.sim.plant import joint_plant_of

    return (arm_plant_of(sc) if sc.mode == "arm" else joint_plant_of(sc)).inputs
