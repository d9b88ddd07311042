"""Recharge: drive to a charger slot the team let this robot have, charge, let the slot go.

Every robot whose model has a ``[battery]`` runs it as its implicit ``recharge``
behaviour set (no mission task names it). Its robot node's battery
(``robot.battery``, :class:`cams.runtime.battery.NodeBattery`) holds the
charger claim: while the robot queues for a slot it waits beside the charger,
out of the slots' way, and once the claim gives it a slot it drives there and
charges until the battery says it is done; then it lets the slot go and drives
off it, beside the charger, so that no robot parks on a slot. Losing the slot (a
teammate's earlier claim heard late, on the field clock) sends it back to wait.
"""

from __future__ import annotations

import math
from typing import Any, ClassVar

from cams.behavior import Behavior, Pose, RobotModel, Status, StepResult, TaskSpec

PLUGGED = 1.0  # footprint radii from its slot point within which a robot at rest charges


class Recharge(Behavior):
    """Implicit for a robot with a [battery], never a task's: to a charger slot, charge, off it."""

    name: ClassVar[str] = "recharge"

    def start(self, task: TaskSpec | None, progress: float) -> None:
        """Begin a recharge: no task, nothing planned yet."""
        self.task, self.params, self.progress = task, None, progress  # type: ignore[assignment]
        self._goal: tuple[str, tuple[float, float]] | None = None

    @property
    def battery(self) -> Any:
        """The robot node's battery (``robot.battery``)."""
        robot: Any = self.robot  # the node's handle, which has one when its model does
        return robot.battery

    def estimate(self, task: TaskSpec, pose: Pose, model: RobotModel) -> float:
        """Not a task's: no time to estimate for ALLIANCE."""
        return 0.0

    def step(self, dt: float) -> StepResult:
        """Drive to where the claim says; charge at the slot."""
        robot, battery = self.robot, self.battery
        goal = battery.goal()
        level = battery.charge.level
        progress = min(1.0, level / battery.spec.recharge_to)
        if goal is None:
            return StepResult(Status.FAILURE, progress)
        if goal != self._goal:
            battery.unplug()
            self._goal = goal
            try:
                robot.navigator.go_to(robot.pose, goal[1], robot.time)
            except ValueError as exc:  # cams.planning.NoPath
                robot.emit("unreachable", task=None, goal=list(goal[1]), reason=str(exc))
                return StepResult(Status.FAILURE, progress)
        nav = robot.navigator
        if not self._at(goal[1]):
            arrival = getattr(nav, "arrival", None)
            if arrival is not None and arrival.status == "missed":
                self._goal = None  # PP gave the goal up: plan again from here next step
            robot.drive(*nav.step(robot.time, robot.pose, dt))
            return StepResult(Status.RUNNING, progress)
        robot.drive(0.0, 0.0)
        if goal[0] == "leave":  # charged, and off its slot
            return StepResult(Status.SUCCESS, progress)
        if goal[0] == "slot":
            battery.plug()
            if battery.done() and not battery.charged():  # off to a task that fits
                return StepResult(Status.SUCCESS, progress)
        return StepResult(Status.RUNNING, progress)

    def _at(self, point: tuple[float, float]) -> bool:
        """Arrived (PP's goal checker), or at rest near enough to plug in."""
        robot = self.robot
        nav: Any = robot.navigator  # a Navigator: its trajectory too
        if nav.arrived(robot.time, robot.pose):
            return True
        traj = nav.trajectory
        resting = traj is None or robot.time >= traj.t_end
        near = math.dist(robot.pose[:2], point) <= PLUGGED * robot.model.geometry.footprint_radius
        return resting and near

    def stop(self, reason: str = "done") -> None:
        """Leave the robot standing, its reference ramped down."""
        self.stop_leg()
        super().stop(reason)
