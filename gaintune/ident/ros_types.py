"""The ROS 2 message types a bag's messages are decoded with.

A bag recorded by rosbag2 since iron carries the definitions of its messages (an MCAP
file, in its schemas): those are used, so a bag decodes as its robot wrote it. A bag without them
(a humble sqlite3 bag) is decoded with rosbags' store of the distro the bag names; a
bag that names none is humble's (rosbag2 writes `ros_distro` into metadata.yaml since
iron, metadata version 8).

rosbags 0.11.9's stores have `sensor_msgs/msg/JointState` and `trajectory_msgs` for
every distro but no `control_msgs`: `JointTrajectoryControllerState` is registered here
from its .msg file in github.com/ros-controls/control_msgs
(`control_msgs/msg/JointTrajectoryControllerState.msg`, comments left out):

- humble: control_msgs 4.8.0 (tag 4.8.0, commit 58eac12; the same fields since 4.4.0):
  `reference`, `feedback`, `error`, `output` and the deprecated `desired`, `actual`.
- jazzy and kilted: control_msgs 5.8.0 (tag 5.8.0, commit f901df2) and 6.8.0 (tag
  6.8.0, commit 13dacdd), identical; the same fields since 5.3.0, which added
  `speed_scaling_factor`.

Older releases laid the message out differently (humble before 4.4.0 had `desired`,
`actual`, `error` only; jazzy before 5.3.0 no `speed_scaling_factor`): a bag of those
without definitions does not decode, and says so.
"""

from __future__ import annotations

from rosbags.interfaces import Connection, MessageDefinitionFormat
from rosbags.typesys import Stores, TypesysError, get_types_from_idl, get_types_from_msg
from rosbags.typesys import get_typestore as rosbags_typestore
from rosbags.typesys.store import Typestore

from gaintune.ident.log_records import LogError

CONTROLLER_STATE = "control_msgs/msg/JointTrajectoryControllerState"
JOINT_STATE = "sensor_msgs/msg/JointState"

_HUMBLE_CONTROLLER_STATE = """\
std_msgs/Header header
string[] joint_names
trajectory_msgs/JointTrajectoryPoint reference
trajectory_msgs/JointTrajectoryPoint feedback
trajectory_msgs/JointTrajectoryPoint error
trajectory_msgs/JointTrajectoryPoint output
trajectory_msgs/JointTrajectoryPoint desired
trajectory_msgs/JointTrajectoryPoint actual
string[] multi_dof_joint_names
trajectory_msgs/MultiDOFJointTrajectoryPoint multi_dof_reference
trajectory_msgs/MultiDOFJointTrajectoryPoint multi_dof_feedback
trajectory_msgs/MultiDOFJointTrajectoryPoint multi_dof_error
trajectory_msgs/MultiDOFJointTrajectoryPoint multi_dof_output
trajectory_msgs/MultiDOFJointTrajectoryPoint multi_dof_desired
trajectory_msgs/MultiDOFJointTrajectoryPoint multi_dof_actual
"""

_JAZZY_CONTROLLER_STATE = """\
std_msgs/Header header
string[] joint_names
trajectory_msgs/JointTrajectoryPoint reference
trajectory_msgs/JointTrajectoryPoint feedback
trajectory_msgs/JointTrajectoryPoint error
trajectory_msgs/JointTrajectoryPoint output
string[] multi_dof_joint_names
trajectory_msgs/MultiDOFJointTrajectoryPoint multi_dof_reference
trajectory_msgs/MultiDOFJointTrajectoryPoint multi_dof_feedback
trajectory_msgs/MultiDOFJointTrajectoryPoint multi_dof_error
trajectory_msgs/MultiDOFJointTrajectoryPoint multi_dof_output
float64 speed_scaling_factor
"""

# the distros whose bags without definitions are decoded: rosbags' store and the
# controller state's layout of the control_msgs that distro releases
DISTROS: dict[str, tuple[Stores, str]] = {
    "humble": (Stores.ROS2_HUMBLE, _HUMBLE_CONTROLLER_STATE),
    "jazzy": (Stores.ROS2_JAZZY, _JAZZY_CONTROLLER_STATE),
    "kilted": (Stores.ROS2_KILTED, _JAZZY_CONTROLLER_STATE),
}
UNNAMED_DISTRO = "humble"  # rosbag2 before iron wrote no ros_distro


def distro_typestore(distro: str) -> Typestore:
    """rosbags' store of `distro` with control_msgs' controller state registered."""
    store_name, controller_state = DISTROS[distro]
    store = rosbags_typestore(store_name)
    store.register(get_types_from_msg(controller_state, CONTROLLER_STATE))
    return store


def _carried_types(connection: Connection) -> Typestore:
    """The types of the definitions `connection` carries (msg or IDL text, with every
    type it refers to), as rosbags' own AnyReader reads them."""
    definition = connection.msgdef
    store = rosbags_typestore(Stores.EMPTY)
    if definition.format == MessageDefinitionFormat.MSG:
        store.register(get_types_from_msg(definition.data, connection.msgtype))
        return store
    separator = "=" * 80 + "\n"
    parts = definition.data.split(separator)[1:] if separator in definition.data else []
    for part in parts or [definition.data]:
        idl = part.split("\n", 1)[1] if part.startswith("IDL: ") else part
        store.register(get_types_from_idl(idl))
    return store


def typestore_for(connection: Connection, ros_distro: str | None, source: str) -> Typestore:
    """The types to decode `connection`'s messages with: the bag's own definitions, or
    those of the distro it was recorded on; a type hash the bag holds must match."""
    if connection.msgdef.format != MessageDefinitionFormat.NONE:
        try:
            return _carried_types(connection)
        except TypesysError as e:
            raise LogError(
                f"{source}: {connection.topic}: its message definition does not parse: {e}"
            ) from None
    distro = ros_distro or UNNAMED_DISTRO
    if distro not in DISTROS:
        raise LogError(
            f"{source}: {connection.topic}: the bag carries no message definitions and was "
            f"recorded on {distro!r}; without them gaintune decodes bags of "
            f"{', '.join(DISTROS)}"
        )
    store = distro_typestore(distro)
    if connection.digest and store.hash_rihs01(connection.msgtype) != connection.digest:
        raise LogError(
            f"{source}: {connection.topic}: {connection.msgtype} is not the {distro} "
            f"definition (type hash {connection.digest}); record with message definitions"
        )
    return store
