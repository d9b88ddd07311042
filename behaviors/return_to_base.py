"""Return to base: PP to the task's goal, or to the robot's start pose when it has none."""

from __future__ import annotations

from typing import ClassVar

from behaviors.path_planner import PathPlanner
from cams.behavior import Pose, RobotModel, TaskSpec, travel_time


class ReturnToBase(PathPlanner):
    """Drive home and stop: the task's ``goal`` if given, else where the robot started."""

    name: ClassVar[str] = "return_to_base"
    requires: ClassVar[tuple[str, ...]] = ()
    accepts: ClassVar[tuple[str, ...]] = ("goal",)

    def target(self) -> tuple[float, ...]:
        """The base pose."""
        if self.task.goal is not None:
            return self.task.goal
        return self.robot.mission.robot(self.robot.id).start

    def estimate(self, task: TaskSpec, pose: Pose, model: RobotModel) -> float:
        """Travel home; without a ``goal``, to this robot's start (a teammate's is unknown)."""
        base = task.goal if task.goal is not None else self.robot.mission.robot(self.robot.id).start
        return travel_time(self.robot, model, pose, base)
