"""Survey: visit a list of points in order, each a PP leg."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

from behaviors.path_planner import PathPlanner
from cams.behavior import POINT, Pose, RobotModel, Status, StepResult, TaskSpec, spec, tour_time


@dataclass(frozen=True, kw_only=True)
class SurveyParams:
    """A survey task's parameters (``[tasks.params]``)."""

    points: list[tuple[float, ...]] = spec(length=2, kind=POINT, doc="x, y to visit, in order")


class Survey(PathPlanner):
    """Visit ``params.points`` in order; progress is the share of points visited.

    A takeover at progress p starts at point ``floor(p * n)``: the points a
    teammate already reported visited are not driven again.
    """

    name: ClassVar[str] = "survey"
    requires: ClassVar[tuple[str, ...]] = ()
    Params: ClassVar[type] = SurveyParams

    def start(self, task: TaskSpec, progress: float) -> None:
        """Skip the points the team has already visited."""
        super().start(task, progress)
        self.next = math.floor(progress * len(self.points()) + 1e-9)

    def estimate(self, task: TaskSpec, pose: Pose, model: RobotModel) -> float:
        """Travel along the planned legs through the points not yet visited."""
        points: list[tuple[float, ...]] = task.params.points
        left = math.floor(self.robot.task_progress(task.id) * len(points) + 1e-9)
        return tour_time(self.robot, model, pose, points[left:])

    def points(self) -> list[tuple[float, ...]]:
        """The points to visit, in order."""
        points: list[tuple[float, ...]] = self.params.points
        return points

    def target(self) -> tuple[float, ...]:
        """The next point to visit."""
        return self.points()[self.next]

    def step(self, dt: float) -> StepResult:
        """Drive to the next point; count it on arrival."""
        n = len(self.points())
        if self.next < n:
            if self.leg is None and not self.go_to(self.target()):
                return self.failure()
            if self.follow(dt):
                self.next += 1
                self.leg = None
            share = 0.0 if self.leg is None else 0.99 * self.leg_share()
            self.progress = max(self.progress, (self.next + share) / n)
        if self.next >= n:
            self.progress = 1.0
            return StepResult(Status.SUCCESS, 1.0)
        return StepResult(Status.RUNNING, self.progress)
