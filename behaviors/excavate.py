"""Excavate: drive to the dig site with PP, then dig for the task's amount of work."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from behaviors.path_planner import PathPlanner
from cams.behavior import Pose, RobotModel, Status, StepResult, TaskSpec, spec, travel_time


@dataclass(frozen=True, kw_only=True)
class ExcavateParams:
    """An excavate task's parameters (``[tasks.params]``)."""

    rough_slowdown: float = spec(
        1.0, min=0.0, doc="extra dig time at the robot's roughness limit, as a share"
    )
    power: float = spec(0.0, min=0.0, doc="W the dig draws beyond idle power (a battery pays it)")


class Excavate(PathPlanner):
    """Dig ``work`` seconds (on smooth ground) at ``site``; rough ground digs slower.

    Dig rate = 1 / (1 + rough_slowdown * roughness / max_roughness) work-seconds
    per second, with the roughness of the prior map at the site and the robot's
    ground clearance ``max_roughness``: at the robot's roughness limit digging
    takes ``1 + rough_slowdown`` times as long. Progress is the share of work
    dug, so a takeover digs only what is left. Driving to the site is not work.
    """

    name: ClassVar[str] = "excavate"
    requires: ClassVar[tuple[str, ...]] = ("site",)
    Params: ClassVar[type] = ExcavateParams

    def start(self, task: TaskSpec, progress: float) -> None:
        """Head for the site; digging starts on arrival."""
        super().start(task, progress)
        self._digging = False

    def target(self) -> tuple[float, ...]:
        """The dig site."""
        assert self.task.site is not None  # guaranteed by ``requires`` on validation
        return self.task.site

    def dig_rate(self) -> float:
        """Work-seconds dug per second at the site (1 on perfectly smooth ground)."""
        x, y = self.target()
        roughness = self.robot.roughness_at(x, y)
        slowdown = self.params.rough_slowdown
        return 1.0 / (1.0 + slowdown * roughness / self.robot.model.limits.max_roughness)

    def estimate(self, task: TaskSpec, pose: Pose, model: RobotModel) -> float:
        """Travel to the site along the planned path, then dig the work not yet dug."""
        assert task.site is not None  # guaranteed by ``requires`` on validation
        slowdown = self.robot.roughness_at(*task.site) / model.limits.max_roughness
        rate = 1.0 / (1.0 + task.params.rough_slowdown * slowdown)  # dig_rate, for ``model``
        left = task.work * (1.0 - self.robot.task_progress(task.id))
        return travel_time(self.robot, model, pose, task.site) + left / rate

    def energy(self, task: TaskSpec, pose: Pose, model: RobotModel) -> float:
        """The legs and idle power (the base class's), and the dig's own power over its time."""
        assert task.site is not None  # guaranteed by ``requires`` on validation
        slowdown = self.robot.roughness_at(*task.site) / model.limits.max_roughness
        rate = 1.0 / (1.0 + task.params.rough_slowdown * slowdown)
        left = task.work * (1.0 - self.robot.task_progress(task.id))
        return super().energy(task, pose, model) + task.params.power * left / rate

    def step(self, dt: float) -> StepResult:
        """Drive to the site, then dig standing still."""
        if not self._digging:
            if self.leg is None and not self.go_to(self.target()):
                return self.failure()
            self._digging = self.follow(dt)
            if not self._digging:
                return StepResult(Status.RUNNING, self.progress)
        self.robot.drive(0.0, 0.0)
        self.spend(self.params.power * dt)
        work = self.task.work
        self.progress = 1.0 if work <= 0 else min(1.0, self.progress + dt * self.dig_rate() / work)
        return StepResult(Status.SUCCESS if self.progress >= 1.0 else Status.RUNNING, self.progress)
