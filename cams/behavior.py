"""The plug-in API, at the import path third-party behaviours use.

``from cams.behavior import Behavior, RobotHandle, Status, StepResult`` is the
stable way in, with ``spec``, ``POINT`` and ``SOURCE`` to declare parameters and
capabilities; the code lives in :mod:`cams.team.behavior` (the base class and
the handle), :mod:`cams.config.params` (parameters, capabilities) and
:mod:`cams.config.registry` (the entry-point registry). See docs/plugins.md.
"""

from cams.config.hooks import CapableRobot, Problem
from cams.config.params import POINT, SOURCE, NoParams
from cams.config.registry import (
    ENTRY_POINT_GROUP,
    UnknownBehavior,
    installed_behaviors,
    load_behavior,
)
from cams.config.schema import spec
from cams.team.behavior import Behavior, Navigation, Pose, RobotHandle, Status, StepResult

__all__ = [
    "ENTRY_POINT_GROUP",
    "Behavior",
    "CapableRobot",
    "POINT",
    "SOURCE",
    "Navigation",
    "NoParams",
    "Pose",
    "Problem",
    "RobotHandle",
    "Status",
    "StepResult",
    "UnknownBehavior",
    "installed_behaviors",
    "load_behavior",
    "spec",
]
