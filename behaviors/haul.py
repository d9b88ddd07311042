"""Haul: shuttle spoil from a dig site to a dump, never more than was dug."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

from behaviors.path_planner import PathPlanner
from cams.behavior import (
    POINT,
    SOURCE,
    Pose,
    RobotModel,
    Status,
    StepResult,
    TaskSpec,
    spec,
    travel_energy,
    travel_time,
)

_EPS = 1e-9


@dataclass(frozen=True, kw_only=True)
class HaulParams:
    """A haul task's parameters (``[tasks.params]``)."""

    source: str = spec(kind=SOURCE, of=("excavate",), doc="the excavate task whose spoil is moved")
    dump: tuple[float, ...] = spec(length=2, kind=POINT, doc="x, y where the spoil is unloaded")


@dataclass(frozen=True, kw_only=True)
class Bucket:
    """The hauler's ``bucket`` capability (robot file ``[capabilities]``)."""

    capacity: float = spec(min=0.0, min_exclusive=True, doc="units of spoil (work units) per trip")


class Haul(PathPlanner):
    """Move ``work`` units of spoil from ``site`` to ``params.dump``, a bucketful per trip.

    The spoil is what the ``params.source`` (excavate) task produced: its progress
    share of ``work`` is what exists, so the haul's progress can never pass its
    source's. Progress counts only unloaded spoil: a hauler lost with a load
    loses that load from the count and a teammate fetches it again. A trip
    carries at most the robot's ``bucket.capacity``.
    """

    name: ClassVar[str] = "haul"
    requires: ClassVar[tuple[str, ...]] = ("site",)
    Params: ClassVar[type] = HaulParams
    capabilities: ClassVar[dict[str, type]] = {"bucket": Bucket}

    def available(self, task: TaskSpec) -> float:
        """Units dug but not yet unloaded (including what this robot carries)."""
        dug = self.robot.task_progress(task.params.source) * task.work
        return dug - self.robot.task_progress(task.id) * task.work

    def applicable(self, task: TaskSpec) -> bool:
        """Also needs spoil to move: dug and not yet hauled."""
        return super().applicable(task) and self.available(task) > _EPS

    def blocked(self, task: TaskSpec) -> str | None:
        """No block while its source is still being dug: it waits for spoil."""
        if self.robot.task_progress(task.params.source) < 1.0:
            return None
        return super().blocked(task)

    def estimate(self, task: TaskSpec, pose: Pose, model: RobotModel) -> float:
        """The trips still needed along the planned paths, and no sooner than the dig allows.

        Trips of ``capacity`` each: to the site, then dump and back until the last
        load; the last load cannot leave before the source's remaining work is dug.
        """
        assert task.site is not None  # guaranteed by ``requires`` on validation
        dump, capacity = task.params.dump, Bucket(**model.capabilities["bucket"]).capacity
        trips = math.ceil(task.work * (1.0 - self.robot.task_progress(task.id)) / capacity)
        if trips <= 0:
            return 0.0
        there = travel_time(self.robot, model, task.site, dump)
        back = travel_time(self.robot, model, dump, task.site)
        drive = travel_time(self.robot, model, pose, task.site) + trips * there + (trips - 1) * back
        source = next(t for t in self.robot.mission.tasks if t.id == task.params.source)
        dig_left = source.work * (1.0 - self.robot.task_progress(source.id))
        return max(drive, dig_left + there)

    def energy(self, task: TaskSpec, pose: Pose, model: RobotModel) -> float:
        """Every trip's legs (each driven ``trips`` times) and idle power over the estimate."""
        assert task.site is not None  # guaranteed by ``requires`` on validation
        dump, capacity = task.params.dump, Bucket(**model.capabilities["bucket"]).capacity
        trips = math.ceil(task.work * (1.0 - self.robot.task_progress(task.id)) / capacity)
        if trips <= 0:
            return 0.0
        there = travel_energy(self.robot, model, task.site, dump)
        back = travel_energy(self.robot, model, dump, task.site)
        legs = travel_energy(self.robot, model, pose, task.site) + trips * there
        seconds = self.estimate(task, pose, model)
        return legs + (trips - 1) * back + model.power.idle_power * seconds

    def start(self, task: TaskSpec, progress: float) -> None:
        """Start empty, heading for the dig site."""
        super().start(task, progress)
        self._load = 0.0
        mission = self.robot.mission
        source = next(t for t in mission.tasks if t.id == task.params.source)
        diggers = [
            mission.model_of(r.id)
            for r in mission.robots
            if source.behavior in r.behaviors and r.id != self.robot.id
        ]
        self._digger = max(
            ((m.geometry.footprint_radius, m.safety.separation) for m in diggers), default=None
        )

    def target(self) -> tuple[float, ...]:
        """The dump when loaded, else beside the dig site: at a standoff from its digger."""
        if self._load > 0:
            return self.params.dump
        site = self.task.site
        assert site is not None  # guaranteed by ``requires`` on validation
        return site if self._digger is None else self.robot.standoff(site, *self._digger)

    def step(self, dt: float) -> StepResult:
        """One shuttle step: drive, load at the site, unload at the dump."""
        task = self.task
        if task.work <= 0:
            self.progress = 1.0
            return StepResult(Status.SUCCESS, 1.0)
        if self.leg is None and not self.go_to(self.target()):
            return self.failure()
        if self.follow(dt):
            if self._load > 0:  # at the dump
                self.progress = min(1.0, self.progress + self._load / task.work)
                self._load = 0.0
                self.robot.emit("unloaded", task=task.id, progress=self.progress)
                self.leg = None
            else:  # at the site: take what has been dug, up to capacity
                capacity = self.capability("bucket").capacity
                self._load = min(capacity, max(0.0, self.available(task)))
                if self._load <= _EPS:  # nothing dug yet: the leg kept, it stands and waits
                    self._load = 0.0
                else:
                    self.leg = None
        if self.progress >= 1.0 - _EPS:
            self.progress = 1.0
            return StepResult(Status.SUCCESS, 1.0)
        return StepResult(Status.RUNNING, self.progress)
