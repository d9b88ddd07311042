"""Mission control's books: the task ledger (from progress) and each robot's entry (from state).

Kept apart from :mod:`cams.runtime.mission_control` so the report can rebuild a
summary from a recording with the very same rules, and so that every robot node
trusts teammates' progress by the same rules (:class:`Holders`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from cams.config.mission import Mission
from cams.motion.segments import wrap_angle
from cams.net.messages import Activity, Progress, State

HISTORY = 4  # activities kept per robot: enough to judge a progress sent just before a change


class Holders:
    """Who holds which task, per each robot's latest activities: the rule for progress.

    Progress and completion count only from a robot of the mission that may run
    the task and whose latest activity at the progress's time names it. A robot
    that lets a task go in tick k may still report progress stamped at the start
    of tick k (the end of tick k-1): the activity just before that time counts too.
    """

    def __init__(self, mission: Mission):
        self.capable = {
            r.id: {t.id for t in mission.tasks if t.behavior in r.behaviors} for r in mission.robots
        }
        self._heard: dict[str, list[tuple[float, str | None]]] = {r: [] for r in self.capable}

    def hear(self, a: Activity) -> None:
        """Note a robot's activity (one of the mission's robots: others are ignored)."""
        heard = self._heard.get(a.robot)
        if heard is not None:
            heard.append((a.t, a.task))
            del heard[:-HISTORY]

    def refusal(self, p: Progress) -> str | None:
        """Why ``p`` must not count, or None when its robot holds the task."""
        if p.robot not in self.capable:
            return f"{p.robot!r} is not a robot of the mission"
        if p.task not in self.capable[p.robot]:
            return f"{p.robot!r} may not run task {p.task!r}"
        before = [task for t, task in self._heard[p.robot] if t < p.t]
        upto = [task for t, task in self._heard[p.robot] if t <= p.t]
        if p.task not in (before[-1:] + upto[-1:]):
            return f"{p.robot!r} does not hold task {p.task!r} (its latest activity)"
        return None


@dataclass
class TaskEntry:
    """What the ledger knows about one task."""

    id: str
    behavior: str
    done: bool = False
    progress: float = 0.0
    done_by: str | None = None
    started: float | None = None
    finished: float | None = None
    holders: list[str] = field(default_factory=list)


class TaskLedger:
    """Task state from progress messages (``robot/<id>/progress/<task>``): progress, holders."""

    def __init__(self, mission: Mission):
        self.tasks = {t.id: TaskEntry(t.id, t.behavior) for t in mission.tasks}
        self.holders = Holders(mission)
        self._first: dict[str, dict[str, float]] = {}  # task → robot → first report time

    def take(self, message: Activity | Progress) -> str | None:
        """Apply an activity or a progress message; why it was refused, or None."""
        if isinstance(message, Activity):
            self.holders.hear(message)
            return None
        return self.update(message)

    def update(self, p: Progress) -> str | None:
        """Apply one progress message, or say why it does not count (never backwards)."""
        entry = self.tasks.get(p.task)
        if entry is None:
            return f"no task {p.task!r} in the mission"
        why = self.holders.refusal(p)
        if why:
            return why
        entry.started = p.t if entry.started is None else min(entry.started, p.t)
        # each holder once, ordered by when it first reported (ties by id, not by arrival)
        first = self._first.setdefault(p.task, {})
        first[p.robot] = min(first.get(p.robot, p.t), p.t)
        entry.holders = sorted(first, key=lambda r: (first[r], r))
        entry.progress = max(entry.progress, min(max(p.progress, 0.0), 1.0))
        if p.done and (not entry.done or (p.t, p.robot) < (entry.finished, entry.done_by)):
            entry.done, entry.done_by, entry.finished = True, p.robot, p.t
            entry.progress = 1.0
        return None

    def all_done(self) -> bool:
        """Whether every task is finished."""
        return all(e.done for e in self.tasks.values())

    def summary(self) -> list[dict[str, Any]]:
        """The ``tasks`` list of summary.json."""
        return [e.__dict__ | {"holders": list(e.holders)} for e in self.tasks.values()]


@dataclass
class RobotEntry:
    """What control knows about one robot, from its state messages and liveliness."""

    id: str
    alive: bool = False
    joined: bool = False
    last: State | None = None
    min_clearance: float = math.inf
    acked: int = -1
    alive_at_end: bool | None = None

    def update(self, s: State) -> None:
        """Keep the newest state, the tick it acknowledges and the closest approach."""
        self.last = s
        self.acked = max(self.acked, s.tick)
        if s.clearance is not None:
            self.min_clearance = min(self.min_clearance, s.clearance)

    def summary(self) -> dict[str, Any]:
        """The robot's entry in summary.json."""
        s = self.last
        return {
            "id": self.id,
            "alive": self.alive if self.alive_at_end is None else self.alive_at_end,
            "distance": s.distance if s else 0.0,
            "energy": s.energy if s else 0.0,
            "replans": s.replans if s else 0,
            "takeovers": s.takeovers if s else 0,
            "final_pose": [*s.pose[:2], wrap_angle(s.pose[2])] if s else None,  # θ in (−π, π]
            "min_clearance": self.min_clearance if math.isfinite(self.min_clearance) else None,
        }
