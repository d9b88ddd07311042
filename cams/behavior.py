"""The plug-in API, at the import path third-party behaviours use: import from here only.

``from cams.behavior import Behavior, Status, StepResult, spec`` is the stable
way in. What a behaviour may use, and nothing else (the stock behaviours in
``behaviors/`` use only these names, and a test holds them to it):

* the base class :class:`Behavior` with its lifecycle (``setup``, ``applicable``,
  ``start``, ``step``, ``stop(reason)``, ``estimate``, ``energy``, ``check``) and
  its PP legs (``go_to``, ``follow``, ``leg``, ``unreachable``: :class:`Leg`);
* the :class:`RobotHandle` it is given: ``drive``/``velocity`` commands, ``pose``,
  ``time``, ``navigator``, ``site_map`` (:class:`MapView`), ``teammates``
  (:class:`Teammate`), ``task_progress``, ``emit``, ``standoff``;
* estimates on the robot's own map: :func:`travel_time`, :func:`travel_energy`,
  :func:`tour_time` and :func:`travel` (both at once);
* declarations: ``spec`` fields with ``POINT``/``SOURCE`` kinds for parameters
  and capabilities, :class:`CapableRobot` and :data:`Problem` for ``check``;
  :class:`TaskSpec`, :class:`RobotModel` and :data:`Pose` for annotations;
* the registry: :func:`load_behavior`, :func:`installed_behaviors`.

The code lives in :mod:`cams.team.behavior`, :mod:`cams.team.legs`,
:mod:`cams.team.views`, :mod:`cams.team.estimate`, :mod:`cams.config.params`,
:mod:`cams.config.hooks` and :mod:`cams.config.registry`. See docs/plugins.md.
"""

from cams.config.hooks import CapableRobot, Problem
from cams.config.params import POINT, SOURCE, NoParams
from cams.config.registry import (
    ENTRY_POINT_GROUP,
    UnknownBehavior,
    installed_behaviors,
    load_behavior,
)
from cams.config.robot_model import RobotModel
from cams.config.schema import spec
from cams.config.tasks import TaskSpec
from cams.team.behavior import Behavior, Navigation, Pose, RobotHandle, Status, StepResult
from cams.team.estimate import tour_time, travel, travel_energy, travel_time
from cams.team.legs import Leg
from cams.team.views import MapView, Teammate

__all__ = [
    "ENTRY_POINT_GROUP",
    "Behavior",
    "CapableRobot",
    "Leg",
    "MapView",
    "Navigation",
    "NoParams",
    "POINT",
    "Pose",
    "Problem",
    "RobotHandle",
    "RobotModel",
    "SOURCE",
    "Status",
    "StepResult",
    "TaskSpec",
    "Teammate",
    "UnknownBehavior",
    "installed_behaviors",
    "load_behavior",
    "spec",
    "tour_time",
    "travel",
    "travel_energy",
    "travel_time",
]
