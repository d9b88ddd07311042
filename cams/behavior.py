"""The plug-in API, at the import path third-party behaviours use.

``from cams.behavior import Behavior, RobotHandle, Status, StepResult`` is the
stable way in; the code lives in :mod:`cams.team.behavior` (the base class and
the handle) and :mod:`cams.config.registry` (the entry-point registry).
"""

from cams.config.registry import (
    ENTRY_POINT_GROUP,
    UnknownBehavior,
    installed_behaviors,
    load_behavior,
)
from cams.team.behavior import Behavior, Navigation, Pose, RobotHandle, Status, StepResult

__all__ = [
    "ENTRY_POINT_GROUP",
    "Behavior",
    "Navigation",
    "Pose",
    "RobotHandle",
    "Status",
    "StepResult",
    "UnknownBehavior",
    "installed_behaviors",
    "load_behavior",
]
