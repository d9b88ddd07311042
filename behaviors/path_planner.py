"""PP, the path-planner behaviour: plan, generate a trajectory and track it to a goal.

The mining behaviours are built on it: each is a sequence of PP legs (goals)
with work between them. Planning, trajectory generation and tracking live in
the robot's navigator (``cams.motion.navigation.Navigator``); this class only decides
where to go next and turns arrival into task progress.
"""

from __future__ import annotations

from typing import ClassVar

from cams.behavior import Behavior, Pose, Status, StepResult
from cams.config.mission import TaskSpec
from cams.config.robot_model import RobotModel
from cams.team.estimate import travel_time


class PathPlanner(Behavior):
    """Drive to the task's ``goal`` pose; progress is the share of the trip's planned time."""

    name: ClassVar[str] = "path_planner"
    requires: ClassVar[tuple[str, ...]] = ("goal",)

    failed: bool = False  # set once the goal proved unreachable or missed; ALLIANCE then lets go
    _goal: tuple[float, ...] | None = None
    _reported: object = None  # the navigator's last Arrival already emitted

    def applicable(self, task: TaskSpec) -> bool:
        """Not done, dependencies done, and not found unreachable by this robot."""
        return not self.failed and super().applicable(task)

    def start(self, task: TaskSpec, progress: float) -> None:
        """Resume at the team's progress; the first leg is planned on the first step."""
        super().start(task, progress)
        self._goal = None
        self._resumed_at = progress

    def stop(self, reason: str = "done") -> None:
        """Give the leg up too: PP's reference ramps down, so no replan follows a dropped task."""
        self.robot.navigator.stop(self.robot.time)
        super().stop(reason)

    def target(self) -> tuple[float, ...]:
        """Goal of the current leg; subclasses pick theirs."""
        assert self.task.goal is not None  # guaranteed by ``requires`` on validation
        return self.task.goal

    def estimate(self, task: TaskSpec, pose: Pose, model: RobotModel) -> float:
        """Travel along the planned path to the goal at the model's speeds."""
        assert task.goal is not None  # guaranteed by ``requires`` on validation
        return travel_time(self.robot, model, pose, task.goal)

    def head_to(self, goal: tuple[float, ...]) -> bool:
        """Plan a leg to ``goal`` from here; False (and an event) if no path reaches it."""
        robot = self.robot
        try:
            trajectory = robot.navigator.go_to(robot.pose, goal, robot.time)
        except ValueError as exc:  # cams.planning.NoPath
            self.failed = True
            robot.emit("unreachable", task=self.task.id, goal=list(goal), reason=str(exc))
            return False
        self._goal = goal
        self._leg_start = robot.time
        self._leg_duration = float(trajectory.duration)
        return True

    def travel(self, dt: float) -> bool:
        """Track the current leg for ``dt``; True (robot standing) once it has arrived."""
        robot = self.robot
        if robot.navigator.arrived(robot.time, robot.pose):
            robot.drive(0.0, 0.0)
            self._report()
            return True
        robot.drive(*robot.navigator.step(robot.time, robot.pose, dt))
        self._report()
        return False

    def _report(self) -> None:
        """Emit PP's goal-checker outcome once per leg: ``arrived`` or ``missed`` and residual.

        A missed goal (an obstacle took it, or corrections ran out) fails the task.
        """
        arrival = getattr(self.robot.navigator, "arrival", None)
        if arrival is None or arrival is self._reported:
            return
        self._reported = arrival
        kind, fields = arrival.event()
        self.robot.emit(kind, task=self.task.id, **fields)
        if kind == "missed":
            self.failed = True

    def leg_share(self) -> float:
        """Share (0..1) of the current leg's planned time that has passed."""
        if self._goal is None or self._leg_duration <= 0.0:
            return 0.0
        return min(1.0, (self.robot.time - self._leg_start) / self._leg_duration)

    def failure(self) -> StepResult:
        """The result once the robot cannot go on."""
        return StepResult(Status.FAILURE, self.progress)

    def step(self, dt: float) -> StepResult:
        """Go to the goal; report the planned-time share, kept below 1 until arrival."""
        if self._goal is None and not self.head_to(self.target()):
            return self.failure()
        if self.travel(dt):
            self.progress = 1.0
            return StepResult(Status.SUCCESS, 1.0)
        if self.failed:  # missed
            return self.failure()
        share = min(0.99, self.leg_share())
        self.progress = max(self.progress, self._resumed_at + (1.0 - self._resumed_at) * share)
        return StepResult(Status.RUNNING, self.progress)
