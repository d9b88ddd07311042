"""An in-process ALLIANCE team: engines trading activity messages directly.

No bus and no physics: each task is an abstract amount of work that an active
robot does at a fixed rate. This is what the ALLIANCE tests and the motivation
figure run on; the robot node (zenoh, bodies, behaviours) runs the same engine
for real. Messages sent in one tick are heard by every live teammate at the
next tick, as over a bus with one tick of latency.

A robot's world view is its engine's: a task is done, a dependency met or a
haul's material available only as far as the robot has heard, so work done
after a failed robot's last broadcast is lost and a takeover resumes from the
last broadcast progress.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

from cams.config.mission import AllianceParams, Mission
from cams.config.params import task_points, task_sources
from cams.team.alliance import Alliance, AllianceEvent, TeammateActivity


@dataclass(frozen=True)
class SimTask:
    """A task for the abstract team: ``duration`` seconds of work for one robot.

    ``source`` (a haul) limits its progress to the source task's progress:
    nothing can be hauled that was not dug.
    """

    id: str
    duration: float
    depends_on: tuple[str, ...] = ()
    source: str | None = None


@dataclass
class TeamRun:
    """What a run produced: every broadcast, per-tick snapshots and engine events."""

    broadcasts: list[TeammateActivity] = field(default_factory=list)
    trace: list[TeammateActivity] = field(default_factory=list)
    events: dict[str, list[AllianceEvent]] = field(default_factory=dict)
    done_at: float | None = None  # first tick after which some engine knew every task done

    def active(self, robot: str) -> list[tuple[float, str | None]]:
        """(time, active task) of one robot at every tick."""
        return [(a.time, a.task) for a in self.trace if a.robot == robot]

    def first_active(self, robot: str, task: str) -> float | None:
        """Time one robot first had ``task`` active, or None."""
        return next((t for t, j in self.active(robot) if j == task), None)


class TeamSim:
    """A team of :class:`Alliance` engines stepped together in simulated time.

    Args:
        sets: robot id → its behaviour sets (task id → parameters).
        tasks: the abstract tasks.
        tick: simulated seconds per ALLIANCE update.
        fail_at: robot id → time it falls silent for good (crash, radio loss).
        liveliness: also tell teammates through :meth:`Alliance.lost` when a
            robot fails (the zenoh liveliness signal), one tick later.
        stalled: (robot, task) pairs on which that robot makes no progress.
        durations: (robot, task) → seconds that robot needs for the whole task,
            instead of the task's ``duration`` (a mixed team).
        pace: robot → its actual speed against ``durations`` (0.5: takes twice
            as long as expected).
        estimates: give every engine an :class:`Estimator` that knows the
            durations, for L-ALLIANCE (``adaptive`` sets); off, Parker's factors.
        arrivals: (time, task, robot → its parameters) of tasks dispatched while the
            team runs (``cams task add``): each robot named gets the set at that time.
    """

    def __init__(
        self,
        sets: Mapping[str, Mapping[str, AllianceParams]],
        tasks: Sequence[SimTask],
        *,
        tick: float = 0.1,
        fail_at: Mapping[str, float] | None = None,
        liveliness: bool = False,
        stalled: set[tuple[str, str]] | frozenset[tuple[str, str]] = frozenset(),
        durations: Mapping[tuple[str, str], float] | None = None,
        pace: Mapping[str, float] | None = None,
        estimates: bool = False,
        arrivals: Sequence[tuple[float, SimTask, Mapping[str, AllianceParams]]] = (),
    ):
        self.tasks = {t.id: t for t in tasks}
        self.arrivals = sorted(arrivals, key=lambda a: a[0])
        for robot, robot_sets in sets.items():
            unknown = sorted(set(robot_sets) - set(self.tasks))
            if unknown:
                raise ValueError(f"robot {robot!r} has behaviour sets for unknown tasks {unknown}")
        if not tick > 0:
            raise ValueError(f"tick must be > 0 s, got {tick!r}")
        self.durations = dict(durations or {})
        self.pace = dict(pace or {})
        self.engines = {
            r: Alliance(r, s, _SimEstimator(self, r) if estimates else None)
            for r, s in sets.items()
        }
        self.tick = tick
        self.fail_at = dict(fail_at or {})
        self.liveliness = liveliness
        self.stalled = set(stalled)

    @classmethod
    def from_mission(
        cls,
        mission: Mission,
        *,
        fail_at: Mapping[str, float] | None = None,
        liveliness: bool = False,
    ) -> TeamSim:
        """The mission's robots and tasks, each task's duration from :func:`nominal_duration`."""
        sets = {r.id: Alliance.from_mission(mission, r.id).sets for r in mission.robots}
        tasks = []
        for t in mission.tasks:
            sources = task_sources(t)  # SimTask follows one: the first parameter of kind source
            duration = nominal_duration(mission, t.id)
            tasks.append(
                SimTask(t.id, duration, tuple(t.depends_on), sources[0] if sources else None)
            )
        return cls(
            sets, tasks, tick=mission.file.mission.tick, fail_at=fail_at, liveliness=liveliness
        )

    def feedback(self, engine: Alliance) -> dict[str, bool]:
        """Sensory feedback of one robot: not done, dependencies done, material there."""
        fb = {}
        for j in engine.sets:
            task = self.tasks[j]
            p = engine.progress(j)
            fb[j] = (
                p < 1.0
                and all(engine.progress(d) >= 1.0 for d in task.depends_on)
                and (task.source is None or p < engine.progress(task.source))
            )
        return fb

    def run(self, until: float, *, stop_when_done: bool = False) -> TeamRun:
        """Step every engine from time 0 to ``until``; return what happened.

        With ``stop_when_done`` the run ends at the first tick after which some
        engine knows every task done (``TeamRun.done_at`` is then that time).
        """
        out = TeamRun(events={r: [] for r in self.engines})
        inbox: list[TeammateActivity] = []
        told_lost: set[str] = set()
        coming = list(self.arrivals)
        for n in range(int(math.floor(until / self.tick + 1e-9)) + 1):
            now = n * self.tick
            while coming and coming[0][0] <= now + 1e-9:  # dispatched: a set on each robot
                _, task, params = coming.pop(0)
                self.tasks[task.id] = task
                for r, p in params.items():
                    self.engines[r].add_set(task.id, p)
            live = {r: e for r, e in self.engines.items() if now < self.fail_at.get(r, math.inf)}
            for e in live.values():
                for msg in inbox:
                    e.hear(msg)
                if self.liveliness:
                    for dead in self.engines.keys() - live.keys() - told_lost:
                        e.lost(dead, now)
            if self.liveliness:
                told_lost |= self.engines.keys() - live.keys()
            inbox = []
            for r, e in live.items():
                task = e.update(now, self.feedback(e), self._done(e))
                out.events[r].extend(e.pop_events())
                if task is not None and (r, task) not in self.stalled:
                    self._work(e, task, now)
                out.trace.append(e.activity(now))
                if e.due_broadcast(now):
                    msg = e.broadcast(now)
                    inbox.append(msg)
                    out.broadcasts.append(msg)
            if out.done_at is None and any(
                all(e.progress(j) >= 1.0 for j in self.tasks) for e in live.values()
            ):
                out.done_at = now
            if stop_when_done and out.done_at is not None:
                break
        return out

    def _done(self, engine: Alliance) -> set[str]:
        """The sets whose tasks the engine knows finished (their feedback false for good)."""
        return {j for j in engine.sets if engine.progress(j) >= 1.0}

    def duration(self, robot: str, task_id: str) -> float:
        """Seconds ``robot`` is expected to need for the whole task."""
        return self.durations.get((robot, task_id), self.tasks[task_id].duration)

    def _work(self, engine: Alliance, task_id: str, now: float) -> None:
        """One tick of work on the active task, from the best-known progress."""
        task = self.tasks[task_id]
        duration = self.duration(engine.robot_id, task_id) / self.pace.get(engine.robot_id, 1.0)
        p = engine.progress(task_id) + (self.tick / duration if duration > 0 else 1.0)
        if task.source is not None:
            p = min(p, engine.progress(task.source))
        engine.record_progress(task_id, min(1.0, p))
        if p >= 1.0:
            engine.completed(task_id, engine.robot_id, now)


class _SimEstimator:
    """Estimates for one engine of a :class:`TeamSim`: the expected duration of what is left."""

    def __init__(self, sim: TeamSim, robot: str):
        self.sim, self.robot = sim, robot

    def estimate(self, robot: str, task: str, since: float) -> float | None:
        """The rest of ``robot``'s duration, from this engine's view of the progress."""
        return self.sim.duration(robot, task) * (1.0 - self.sim.engines[self.robot].progress(task))

    def kind(self, robot: str, task: str) -> str:
        """Robot and task: the abstract team has no models or behaviours."""
        return f"{robot}/{task}"


def nominal_duration(mission: Mission, task_id: str) -> float:
    """A rough time for one robot to do a task, for engine-only runs.

    The task's ``work`` (seconds of work for excavate and haul) plus the
    distance of its site, goal and parameters of kind point (a haul's dump, a
    survey's points) from the centroid of the robot starts, walked at the
    slowest robot's top speed.
    """
    task = next(t for t in mission.tasks if t.id == task_id)
    starts = [r.start[:2] for r in mission.robots]
    here = (sum(p[0] for p in starts) / len(starts), sum(p[1] for p in starts) / len(starts))
    stops = [p[:2] for _, p in task_points(task)]
    length = 0.0
    for stop in stops:
        length += math.dist(here, stop)
        here = stop
    v = min(m.limits.v_max for m in mission.models.values())
    return task.work + length / v
