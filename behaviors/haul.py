"""Haul: shuttle spoil from a dig site to a dump, never more than was dug."""

from __future__ import annotations

import math
from typing import ClassVar

from behaviors.path_planner import PathPlanner
from cams.behavior import Pose, Status, StepResult
from cams.config.mission import TaskSpec
from cams.config.robot_model import RobotModel
from cams.team.estimate import travel_time

_EPS = 1e-9


class Haul(PathPlanner):
    """Move ``work`` units of spoil from ``site`` to ``dump``, ``capacity`` per trip.

    The spoil is what the ``source`` (excavate) task produced: its progress share
    of ``work`` is what exists, so the haul's progress can never pass its
    source's. Progress counts only unloaded spoil: a hauler lost with a load
    loses that load from the count and a teammate fetches it again.
    """

    name: ClassVar[str] = "haul"
    requires: ClassVar[tuple[str, ...]] = ("site", "dump", "source")
    #: Units of spoil (the task's ``work`` units) per trip.
    capacity: ClassVar[float] = 10.0

    def available(self, task: TaskSpec) -> float:
        """Units dug but not yet unloaded (including what this robot carries)."""
        assert task.source is not None  # guaranteed by ``requires`` on validation
        dug = self.robot.task_progress(task.source) * task.work
        return dug - self.robot.task_progress(task.id) * task.work

    def applicable(self, task: TaskSpec) -> bool:
        """Also needs spoil to move: dug and not yet hauled."""
        return super().applicable(task) and self.available(task) > _EPS

    def estimate(self, task: TaskSpec, pose: Pose, model: RobotModel) -> float:
        """The trips still needed along the planned paths, and no sooner than the dig allows.

        Trips of ``capacity`` each: to the site, then dump and back until the last
        load; the last load cannot leave before the source's remaining work is dug.
        """
        assert task.site is not None and task.dump is not None and task.source is not None
        trips = math.ceil(task.work * (1.0 - self.robot.task_progress(task.id)) / self.capacity)
        if trips <= 0:
            return 0.0
        there = travel_time(self.robot, model, task.site, task.dump)
        back = travel_time(self.robot, model, task.dump, task.site)
        drive = travel_time(self.robot, model, pose, task.site) + trips * there + (trips - 1) * back
        source = next(t for t in self.robot.mission.tasks if t.id == task.source)
        dig_left = source.work * (1.0 - self.robot.task_progress(source.id))
        return max(drive, dig_left + there)

    def start(self, task: TaskSpec, progress: float) -> None:
        """Start empty, heading for the dig site."""
        super().start(task, progress)
        self._load = 0.0

    def target(self) -> tuple[float, ...]:
        """The dump when loaded, else the dig site."""
        point = self.task.dump if self._load > 0 else self.task.site
        assert point is not None  # guaranteed by ``requires`` on validation
        return point

    def step(self, dt: float) -> StepResult:
        """One shuttle step: drive, load at the site, unload at the dump."""
        task = self.task
        if task.work <= 0:
            self.progress = 1.0
            return StepResult(Status.SUCCESS, 1.0)
        if self._goal is None and not self.head_to(self.target()):
            return self.failure()
        if self.travel(dt):
            self._goal = None
            if self._load > 0:  # at the dump
                self.progress = min(1.0, self.progress + self._load / task.work)
                self._load = 0.0
                self.robot.emit("unloaded", task=task.id, progress=self.progress)
            else:  # at the site: take what has been dug, up to capacity
                self._load = min(self.capacity, max(0.0, self.available(task)))
                if self._load <= _EPS:  # nothing dug yet: stand and wait at the site
                    self._load = 0.0
                    self._goal = task.site  # the navigator's goal still; arrived stays true
        if self.progress >= 1.0 - _EPS:
            self.progress = 1.0
            return StepResult(Status.SUCCESS, 1.0)
        return StepResult(Status.RUNNING, self.progress)
