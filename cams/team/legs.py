"""PP legs for behaviours: go to a pose, follow the plan, arrive; the stable way to drive.

Every behaviour that drives somewhere before it works is a sequence of legs:
:meth:`Legs.go_to` plans one with the robot's PP (A* on its own map, then the
time-optimal trajectory), :meth:`Legs.follow` tracks it a control step at a time
and says when the robot stands at the goal. PP replans round obstacles learnt
on the way and teammates in the way by itself (the robot node tells it); the
goal stays the behaviour's. What happens is told as events with the task's id:
``leg_planned`` (the goal and the planned seconds, against which ``leg.share``
is the leg's progress) or ``unreachable`` (no path; no leg), PP's own
``replanned`` and ``stop_inserted`` on the way, then ``arrived`` or ``missed``
(PP's goal checker, once per leg, with its residual). After ``unreachable`` or
``missed`` the behaviour's :attr:`Legs.unreachable` is True, so a behaviour
whose ``applicable`` checks it lets ALLIANCE hand the task to a teammate.

:class:`cams.team.behavior.Behavior` has these methods; a plug-in uses them as
``self.go_to(...)``, ``self.follow(dt)`` and ``self.leg``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class Leg:
    """One planned leg: its goal, when it began and its planned seconds."""

    goal: tuple[float, ...]
    began: float
    duration: float

    def share(self, now: float) -> float:
        """Share (0..1) of the leg's planned time that has passed at ``now``."""
        if self.duration <= 0.0:
            return 1.0
        return min(1.0, max(0.0, (now - self.began) / self.duration))


class Legs:
    """The leg-driving part of a behaviour (a mixin of :class:`cams.team.behavior.Behavior`)."""

    robot: Any  # the RobotHandle (set by ``setup``)
    task: Any  # the active TaskSpec (set by ``start``)
    #: The leg being driven (None: none planned, or the last one given up).
    leg: Leg | None = None
    #: A goal proved out of reach (no path, or PP missed it): give the task up.
    unreachable: bool = False
    _told: object = None  # the navigator's last arrival already told

    def go_to(self, goal: Sequence[float]) -> bool:
        """Plan a leg from here to ``goal`` (x, y or x, y, θ); False (an event) if no path."""
        robot = self.robot
        goal = tuple(float(v) for v in goal)
        try:
            trajectory = robot.navigator.go_to(robot.pose, goal, robot.time)
        except ValueError as exc:  # cams.planning.NoPath
            self.unreachable, self.leg = True, None
            robot.emit("unreachable", task=self._task_id(), goal=list(goal), reason=str(exc))
            return False
        self.leg = Leg(goal, robot.time, float(trajectory.duration))
        robot.emit("leg_planned", task=self._task_id(), goal=list(goal), duration=self.leg.duration)
        return True

    def follow(self, dt: float) -> bool:
        """Track the leg for ``dt``; True, the robot standing, once it has arrived.

        With no leg planned the robot stands and it is False.
        """
        robot = self.robot
        if self.leg is None:
            robot.drive(0.0, 0.0)
            return False
        if robot.navigator.arrived(robot.time, robot.pose):
            robot.drive(0.0, 0.0)
            self._tell_arrival()
            return True
        robot.drive(*robot.navigator.step(robot.time, robot.pose, dt))
        self._tell_arrival()
        return False

    def stop_leg(self) -> None:
        """Give the leg up: PP's reference ramps down within its limits, so nothing replans it."""
        self.robot.navigator.stop(self.robot.time)
        self.leg = None

    def _task_id(self) -> str | None:
        task = getattr(self, "task", None)
        return getattr(task, "id", None)

    def _tell_arrival(self) -> None:
        """PP's goal checker's outcome, once per leg: ``arrived`` or ``missed`` (a failure)."""
        arrival = getattr(self.robot.navigator, "arrival", None)
        if arrival is None or arrival is self._told:
            return
        self._told = arrival
        kind, fields = arrival.event()
        self.robot.emit(kind, task=self._task_id(), **fields)
        if kind == "missed":
            self.unreachable = True
