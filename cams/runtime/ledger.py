"""Mission control's books: the task ledger (from progress) and each robot's entry (from state).

Kept apart from :mod:`cams.runtime.mission_control` so the report can rebuild a
summary from a recording with the very same rules.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from cams.config.mission import Mission
from cams.net.messages import Progress, State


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
    """Task state from ``task/<id>/progress`` messages: progress, holders, start and finish."""

    def __init__(self, mission: Mission):
        self.tasks = {t.id: TaskEntry(t.id, t.behavior) for t in mission.tasks}
        self._first: dict[str, dict[str, float]] = {}  # task → robot → first report time

    def update(self, p: Progress) -> bool:
        """Apply one progress message; False if it names no task of the mission."""
        entry = self.tasks.get(p.task)
        if entry is None:
            return False
        entry.started = p.t if entry.started is None else min(entry.started, p.t)
        # each holder once, ordered by when it first reported (ties by id, not by arrival)
        first = self._first.setdefault(p.task, {})
        first[p.robot] = min(first.get(p.robot, p.t), p.t)
        entry.holders = sorted(first, key=lambda r: (first[r], r))
        entry.progress = max(entry.progress, min(max(p.progress, 0.0), 1.0))
        if p.done and (not entry.done or (p.t, p.robot) < (entry.finished, entry.done_by)):
            entry.done, entry.done_by, entry.finished = True, p.robot, p.t
            entry.progress = 1.0
        return True

    def all_done(self) -> bool:
        """Whether every task is finished."""
        return all(e.done for e in self.tasks.values())

    def summary(self) -> list[dict[str, Any]]:
        """The ``tasks`` list of summary.json."""
        return [e.__dict__ | {"holders": list(e.holders)} for e in self.tasks.values()]


@dataclass
class RobotEntry:
    """What control knows about one robot, from its state messages and liveliness.

    ``member``: it is in the lockstep (control waits for its acknowledgement);
    ``lost_at``: simulated time it last left the lockstep (None while a member).
    """

    id: str
    alive: bool = False
    joined: bool = False
    last: State | None = None
    min_clearance: float = math.inf
    acked: int = -1
    alive_at_end: bool | None = None
    member: bool = False
    lost_at: float | None = None

    def update(self, s: State) -> None:
        """Keep the newest state, the tick it acknowledges and the closest approach."""
        if self.last is not None and s.tick < self.last.tick:
            return  # a late duplicate: never step back to an older state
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
            "final_pose": list(s.pose) if s else None,
            "min_clearance": self.min_clearance if math.isfinite(self.min_clearance) else None,
        }
