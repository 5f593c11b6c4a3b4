"""The names a command's option takes, read from their registries: a help string or an
error lists what is registered, so a new controller, optimiser or export format shows up
in every command at once (nothing here spells a name again)."""

from __future__ import annotations

from collections.abc import Iterable

from gaintune.sim.controllers import CONTROLLERS
from gaintune.tuner.best_gains import EXPORT_FORMATS
from gaintune.tuner.optimizers import OPTIMIZERS
from gaintune.tuner.ros2_control import ROS2_NODES, ROS_DISTROS


def one_of(names: Iterable[str]) -> str:
    """The names as a reader lists them: `one_of(["a", "b", "c"]) == "a, b or c"`."""
    listed = list(names)
    return " or ".join(filter(None, (", ".join(listed[:-1]), listed[-1])))


CONTROLLER_NAMES = one_of(CONTROLLERS)
OPTIMIZER_NAMES = one_of(OPTIMIZERS)
EXPORT_FORMAT_NAMES = one_of(EXPORT_FORMATS)
ROS2_NODE_NAMES = one_of(ROS2_NODES)
ROS_DISTRO_NAMES = one_of(ROS_DISTROS)
