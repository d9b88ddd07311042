"""PP, the path-planner behaviour: plan, generate a trajectory and track it to a goal.

The mining behaviours are built on it: each is a sequence of PP legs (goals)
with work between them, driven with the stable API's legs (``go_to``,
``follow``, ``leg``: :mod:`cams.behavior`); planning, trajectory generation and
tracking live in the robot's navigator. This class only decides where to go next
and turns arrival into task progress.
"""

from __future__ import annotations

from typing import ClassVar

from cams.behavior import Behavior, Pose, RobotModel, Status, StepResult, TaskSpec, travel_time


class PathPlanner(Behavior):
    """Drive to the task's ``goal`` pose; progress is the share of the trip's planned time."""

    name: ClassVar[str] = "path_planner"
    requires: ClassVar[tuple[str, ...]] = ("goal",)

    def applicable(self, task: TaskSpec) -> bool:
        """Not done, dependencies done, and not found unreachable by this robot."""
        return not self.unreachable and super().applicable(task)

    def blocked(self, task: TaskSpec) -> str | None:
        """Its goal proved out of reach (no path, or PP missed it): the cause, named."""
        if self.unreachable and self.robot.task_progress(task.id) < 1.0:
            return "its goal proved out of reach from here (no path, or PP missed it)"
        return super().blocked(task)

    def start(self, task: TaskSpec, progress: float) -> None:
        """Resume at the team's progress; the first leg is planned on the first step."""
        super().start(task, progress)
        self.resumed_at = progress

    def stop(self, reason: str = "done") -> None:
        """Give the leg up too: PP's reference ramps down, so no replan follows a dropped task."""
        self.stop_leg()
        super().stop(reason)

    def target(self) -> tuple[float, ...]:
        """Goal of the current leg; subclasses pick theirs."""
        assert self.task.goal is not None  # guaranteed by ``requires`` on validation
        return self.task.goal

    def estimate(self, task: TaskSpec, pose: Pose, model: RobotModel) -> float:
        """Travel along the planned path to the goal at the model's speeds."""
        assert task.goal is not None  # guaranteed by ``requires`` on validation
        return travel_time(self.robot, model, pose, task.goal)

    def leg_share(self) -> float:
        """Share (0..1) of the current leg's planned time that has passed (0 without one)."""
        return 0.0 if self.leg is None else self.leg.share(self.robot.time)

    def failure(self) -> StepResult:
        """The result once the robot cannot go on."""
        return StepResult(Status.FAILURE, self.progress)

    def step(self, dt: float) -> StepResult:
        """Go to the goal; report the planned-time share, kept below 1 until arrival."""
        if self.leg is None and not self.go_to(self.target()):
            return self.failure()
        if self.follow(dt):
            self.progress = 1.0
            return StepResult(Status.SUCCESS, 1.0)
        if self.unreachable:  # missed
            return self.failure()
        share = min(0.99, self.leg_share())
        self.progress = max(self.progress, self.resumed_at + (1.0 - self.resumed_at) * share)
        return StepResult(Status.RUNNING, self.progress)
