"""The ros2_control export against the parameter definitions it must load under.

What the export relies on, copied by hand from ros2_controllers'
`joint_trajectory_controller/src/joint_trajectory_controller_parameters.yaml` (the
generate_parameter_library definition the controller validates its parameters with) on
the branches humble (2.54.0, ad559d9c8), jazzy (4.42.1, ed360c97d) and kilted (5.17.0,
0f8eb14e1): each parameter's name and type, the interfaces `subset_of` allows, and the
values `antiwindup_strategy`'s `one_of` allows.
"""

from __future__ import annotations

from typing import Any

import pytest

from gaintune.sim.controllers import CONTROLLERS, get_controller
from gaintune.sim.plant import joint_plant_of
from gaintune.sim.scenario import Scenario, load_scenario
from gaintune.tuner.best_gains import BestGains, ExportError
from gaintune.tuner.ros2_control import (
    ROS2_CONTROLLERS,
    NotControlToolboxError,
    command_limits,
    ros2_control_document,
    trajectory_constraints,
)
from gaintune.tuner.study import load_study
from tests.conftest import ROOT, SCENARIOS

EXAMPLE = ROOT / "studies" / "examples" / "identify"  # the worked example's robot

DOUBLE, STRING, STRINGS, BOOL = float, str, list, bool
COMMON_TOP = {"joints": STRINGS, "command_interfaces": STRINGS, "state_interfaces": STRINGS}
COMMAND_INTERFACES = {"position", "velocity", "acceleration", "effort"}
STATE_INTERFACES = {"position", "velocity", "acceleration"}
PER_JOINT_CONSTRAINTS = {"trajectory": DOUBLE, "goal": DOUBLE}  # all three distros
JTC = {
    "humble": {
        "gains": {"p": DOUBLE, "i": DOUBLE, "d": DOUBLE, "i_clamp": DOUBLE}
        | {"ff_velocity_scale": DOUBLE, "normalize_error": BOOL, "angle_wraparound": BOOL},
        "antiwindup": set(),
        "constraints": {"stopped_velocity_tolerance": DOUBLE, "goal_time": DOUBLE},
    },
    "jazzy": {
        "gains": {"p": DOUBLE, "i": DOUBLE, "d": DOUBLE, "i_clamp": DOUBLE}
        | {"i_clamp_max": DOUBLE, "i_clamp_min": DOUBLE, "ff_velocity_scale": DOUBLE}
        | {"u_clamp_max": DOUBLE, "u_clamp_min": DOUBLE, "antiwindup_strategy": STRING}
        | {"tracking_time_constant": DOUBLE, "error_deadband": DOUBLE},
        "antiwindup": {"back_calculation", "conditional_integration", "legacy", "none"},
        "constraints": {"stopped_velocity_tolerance": DOUBLE, "goal_time": DOUBLE}
        | {"decelerate_on_cancel": BOOL},
    },
    "kilted": {
        "gains": {"p": DOUBLE, "i": DOUBLE, "d": DOUBLE, "ff_velocity_scale": DOUBLE}
        | {"u_clamp_max": DOUBLE, "u_clamp_min": DOUBLE, "i_clamp_max": DOUBLE}
        | {"i_clamp_min": DOUBLE, "antiwindup_strategy": STRING}
        | {"tracking_time_constant": DOUBLE, "error_deadband": DOUBLE},
        "antiwindup": {"back_calculation", "conditional_integration", "none"},
        "constraints": {"stopped_velocity_tolerance": DOUBLE, "goal_time": DOUBLE}
        | {"decelerate_on_cancel": BOOL},
    },
}


def best_gains(controller: str) -> BestGains:
    """A best-gain file of the declared defaults on the paper's nominal step."""
    scenario = load_scenario(SCENARIOS / "paper_nominal_square.yaml")
    gains = {g.name: g.default for g in get_controller(controller).gains}
    joint = str(scenario.joint)
    return BestGains(controller, {joint: gains}, {"nominal": scenario}, {"nominal": {}}, {})


def check_types(values: dict[str, object], declared: dict[str, type], where: str) -> None:
    for name, value in values.items():
        assert name in declared, f"{where}.{name} is not a parameter of the controller"
        assert isinstance(value, declared[name]), f"{where}.{name}: {value!r}"


def jtc_parameters(best: BestGains) -> dict[str, Any]:
    parameters: dict[str, Any] = ros2_control_document(best)["joint_trajectory_controller"][
        "ros__parameters"
    ]
    return parameters


def check_jtc_document(document: dict[str, Any], distro: str) -> dict[str, Any]:
    """Every name and type of a joint_trajectory_controller parameter file (the export's
    document, or the file read back) against `distro`'s definition (JTC above): the
    controller manager's entry, the interfaces, each joint's gains and tolerances.
    Returns the controller's `ros__parameters`."""
    manager = document["controller_manager"]["ros__parameters"]
    assert manager["joint_trajectory_controller"] == {
        "type": "joint_trajectory_controller/JointTrajectoryController"
    }
    assert isinstance(manager["update_rate"], int) and manager["update_rate"] > 0
    parameters: dict[str, Any] = document["joint_trajectory_controller"]["ros__parameters"]
    definition = JTC[distro]
    check_types({k: parameters[k] for k in COMMON_TOP}, COMMON_TOP, "ros__parameters")
    assert set(parameters) == {*COMMON_TOP, "gains", "constraints"}
    assert parameters["command_interfaces"] == ["effort"]
    assert set(parameters["state_interfaces"]) <= STATE_INTERFACES
    assert set(parameters["command_interfaces"]) <= COMMAND_INTERFACES
    assert set(parameters["gains"]) == set(parameters["joints"])
    for joint in parameters["joints"]:
        gains = parameters["gains"][joint]
        check_types(gains, definition["gains"], f"gains.{joint}")
        if "antiwindup_strategy" in gains:
            assert gains["antiwindup_strategy"] in definition["antiwindup"]
    constraints = dict(parameters["constraints"])
    per_joint = {joint: constraints.pop(joint) for joint in parameters["joints"]}
    check_types(constraints, definition["constraints"], "constraints")
    assert constraints["goal_time"] >= 0.0  # validation: gt_eq [0.0]
    for joint, tolerances in per_joint.items():
        check_types(tolerances, PER_JOINT_CONSTRAINTS, f"constraints.{joint}")
    return parameters


@pytest.mark.parametrize("distro", ["jazzy", "kilted"])
def test_every_exported_name_and_type_is_the_distros_own(distro: str) -> None:
    document = ros2_control_document(best_gains("ros2_pid"), distro=distro)
    check_jtc_document(document, distro)
    manager = document["controller_manager"]["ros__parameters"]
    assert manager["update_rate"] == 1000  # the scenario's 1 kHz: the gains' own rate


def test_the_tolerances_are_the_scenarios_own_bounds() -> None:
    best = best_gains("ros2_pid")
    scenario = best.scenarios["nominal"]
    constraints = jtc_parameters(best)["constraints"]
    reference = joint_plant_of(scenario).inputs.references[0]
    move = max(abs(after - before) for _, _, before, after in reference.edges)
    assert move == pytest.approx(1.0)  # the paper's square wave: 1 rad steps
    assert constraints[str(scenario.joint)] == {
        "trajectory": scenario.metrics.divergence_error_rad,  # past it a run has failed
        "goal": pytest.approx(scenario.metrics.settling_band * move),  # the settling band
    }


def test_a_tolerance_is_written_as_the_user_would_write_it() -> None:
    """0.01 of a 0.1 rad step between home + 0.3 and home + 0.4: the product of the
    band and the move is 0.0010000000000000005; the file says 0.001."""
    scenario = Scenario(
        duration_s=1.0,
        reference={"kind": "step", "amplitude_rad": 0.1, "offset_rad": 0.3, "start_s": 0.1},
    )
    joint = str(joint_plant_of(scenario).inputs.joints[0])
    assert trajectory_constraints([scenario], [joint])[joint]["goal"] == 0.001


def test_ros2_pid_gains_are_refused_for_humble_whose_pid_cannot_run_them() -> None:
    humble = set(JTC["humble"]["gains"])
    assert not humble & {"u_clamp_max", "u_clamp_min", "antiwindup_strategy"}  # the reason
    with pytest.raises(ExportError, match="humble: its control_toolbox PID has no output clamp"):
        ros2_control_document(best_gains("ros2_pid"), distro="humble")
    with pytest.raises(ExportError, match="--ros-distro: 'rolling'"):
        ros2_control_document(best_gains("ros2_pid"), distro="rolling")


def test_only_control_toolbox_s_law_exports() -> None:
    assert ROS2_CONTROLLERS == ("ros2_pid",)
    with pytest.raises(NotControlToolboxError) as refused:
        ros2_control_document(best_gains("pid"))
    assert str(refused.value) == (
        "pid gains do not export to ros2_control: pid's law (a filtered derivative and friction "
        "feedforward) is not control_toolbox's PID, which ros2_control runs; tune ros2_pid "
        "instead"
    )
    assert refused.value.instead == "ros2_pid"
    asked = [("pid_controller", "kilted"), ("joint_trajectory_controller", "humble")]
    for name in set(CONTROLLERS) - {"ros2_pid"}:  # whatever the node or distro asked for
        for node, distro in asked:
            with pytest.raises(NotControlToolboxError, match=f"^{name} gains do not export"):
                ros2_control_document(best_gains(name), node, distro)


def test_the_worked_example_s_clamps_are_inside_the_urdf_s_effort_limits() -> None:
    """The worked example tunes ros2_pid with its clamps fixed within the elbow's 20 Nm
    (`studies/examples/identify/tune.yaml`); its export writes them as they are."""
    spec = load_study(EXAMPLE / "tune.yaml").tune_spec("ros2_pid")
    limits = command_limits(spec.scenarios)
    assert limits == {"elbow": 20.0}  # arm.urdf's <limit effort="20.0">
    fixed = {name: o.fixed for name, o in spec.search_space.items() if o.fixed is not None}
    # fixed in the study, so the gains file says what runs (ros2_pid's default is 30 Nm)
    assert -20.0 <= fixed["i_clamp_min"] and fixed["i_clamp_max"] <= 20.0
    gains = {**get_controller("ros2_pid").defaults(), **fixed}
    best = BestGains("ros2_pid", {"elbow": gains}, {s.name: s for s in spec.scenarios}, {}, {})
    exported = jtc_parameters(best)["gains"]["elbow"]
    assert (exported["i_clamp_min"], exported["i_clamp_max"]) == (-20.0, 20.0)
    assert (exported["u_clamp_min"], exported["u_clamp_max"]) == (-20.0, 20.0)


def test_a_clamp_above_a_joint_s_limit_never_reaches_the_file() -> None:
    """On the example's arm (URDF effort 40 Nm shoulder, 20 Nm elbow), one block per joint:
    a clamp within the joint's limit is written as given, one beyond it as the limit, the
    clamp the simulation applies (`sim.controllers.ros2_pid`)."""
    arm = Scenario.model_validate(
        {
            "name": "arm",
            "mode": "arm",
            "robot": {"urdf": str(EXAMPLE / "arm.urdf")},
            "joint": "elbow",
            "home": [0.4, 0.0],
            "reference": {"kind": "step", "amplitude_rad": 0.2},
        }
    )
    given = {**get_controller("ros2_pid").defaults(), "i_clamp_max": 30.0, "i_clamp_min": -1e4}
    best = BestGains("ros2_pid", {"shoulder": given, "elbow": given}, {"arm": arm}, {}, {})
    parameters = jtc_parameters(best)
    assert parameters["joints"] == ["shoulder", "elbow"]
    shoulder, elbow = (parameters["gains"][joint] for joint in ("shoulder", "elbow"))
    assert (shoulder["i_clamp_min"], shoulder["i_clamp_max"]) == (-40.0, 30.0)
    assert (elbow["i_clamp_min"], elbow["i_clamp_max"]) == (-20.0, 20.0)
    assert shoulder["u_clamp_max"] == 40.0 and elbow["u_clamp_max"] == 20.0
