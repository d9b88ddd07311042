"""What the page shows that changes: robots, tasks, the event log, the mission clock.

A :class:`Board` takes in decoded bus messages (mission control's View, robots'
events and plans, liveliness, the operator's commands and control's replies) and
gives the page plain JSON: :meth:`Board.frame` (every robot and task now) and
:meth:`Board.log_since` (the event lines it has not had yet). It is fed live by
:mod:`cams.console.live` and from a recording by :mod:`cams.console.replay`.
"""

from __future__ import annotations

import collections
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from cams.config.mission import Mission
from cams.motion.trajectory import Trajectory, TrajectoryError
from cams.net.messages import Control, Event, Plan, View
from cams.tools.run import plan_trajectory

LOG_LINES = 500  # event lines kept for a page that connects late
AHEAD_POINTS = 24  # points of a robot's path ahead, as drawn
MEASURED = 1.0  # wall seconds of clock before the speed is shown: less is noise
#: Events that say a task changed hands or a robot's fate: the log shows these.
LOGGED = {
    "activate": "claims",
    "takeover": "takes over",
    "released": "released",
    "finished": "finished",
    "canceled": "let go of a canceled",
    "give_up": "gives up",
    "fault": "fault",
    "robot_failed": "failed",
    "collision": "collision",
    "stopped": "stopped",
    "depleted": "depleted",
    "unreachable": "cannot reach",
    "link_lost": "link lost",
    "link_back": "link back",
}
#: A robot's colour on the page says which of these it is in.
STATES = ("working", "idle", "stopped", "out", "lost", "depleted", "ended", "joining")


@dataclass
class _Robot:
    alive: bool | None = None  # None until its liveliness token was seen
    pose: list[float] | None = None
    v: float = 0.0
    t: float = 0.0
    task: str | None = None
    charge: float | None = None
    stopped: bool = False
    plan: Trajectory | None = None
    retired: str | None = None  # out of service (decommissioned: reassign or finish)


@dataclass
class _Task:
    behavior: str
    state: str = "ready"
    progress: float = 0.0
    holder: str | None = None
    priority: int = 0
    waiting_since: float | None = 0.0  # sim time it became ready (None: not waiting)
    waited: float = 0.0  # s it waited before it was last taken up


@dataclass
class Board:
    """The console's picture of one mission; ``clock`` is the wall clock for its speed."""

    mission: Mission
    clock: Callable[[], float] = time.monotonic
    t: float = 0.0
    ended: str | None = None
    robots: dict[str, _Robot] = field(init=False)
    tasks: dict[str, _Task] = field(init=False)
    zones: dict[str, list[list[float]]] = field(default_factory=dict)  # closed at run time
    log: collections.deque[dict[str, Any]] = field(init=False)
    seq: int = 0  # event lines logged so far
    _first: tuple[float, float] | None = None  # (wall, sim) at the first view
    _wall: float = 0.0

    def __post_init__(self) -> None:
        self.robots = {r.id: _Robot() for r in self.mission.robots}
        self.tasks = {t.id: _Task(t.behavior) for t in self.mission.tasks}
        self.log = collections.deque(maxlen=LOG_LINES)

    # -- in ----------------------------------------------------------------------------
    def view(self, v: View) -> None:
        """Mission control's view: every robot's newest state, every task's entry."""
        for rid, seen in v.robots.items():
            r = self.robots.get(rid)
            if r is None:
                continue
            r.pose, r.v, r.t, r.task = seen.pose, seen.v, seen.t, seen.task
            r.charge, r.stopped = seen.charge, seen.stopped
        for tid, entry in v.tasks.items():
            task = self.tasks.get(tid)
            if task is None:
                task = self.tasks[tid] = _Task("?")  # added while it runs (cams task add)
            state = entry.state or ("completed" if entry.done else task.state)
            self._waiting(task, state, v.t)
            task.state, task.progress, task.holder = state, entry.progress, entry.holder
            task.priority = entry.priority
        self.at(v.t)

    def _waiting(self, task: _Task, state: str, t: float) -> None:
        """Follow how long a ready task waits for a robot to take it up."""
        if state == "ready" and task.waiting_since is None:
            task.waiting_since = t
        elif state != "ready" and task.waiting_since is not None:
            if state == "underway":
                task.waited = t - task.waiting_since
            task.waiting_since = None

    def at(self, t: float) -> None:
        """Simulated time ``t`` was seen now (for the clock and its speed)."""
        if t > self.t:
            self.t, self._wall = t, self.clock()
            if self._first is None:
                self._first = (self._wall, t)

    def plan(self, p: Plan) -> None:
        """A robot's new trajectory: its path ahead from now on."""
        r = self.robots.get(p.robot)
        if r is not None:
            try:
                r.plan = plan_trajectory(p)
            except (TrajectoryError, KeyError, TypeError, ValueError):
                r.plan = None  # a table that is no trajectory: no path drawn

    def event(self, e: Event) -> None:
        """A robot's (or control's) event: the log keeps those that matter to an operator."""
        said = LOGGED.get(e.event)
        if said is None:
            return
        r = self.robots.get(e.robot)
        if e.event == "stopped" and r is not None:
            r.stopped = True
        elif e.event == "released" and r is not None and (e.detail or {}).get("by") == "operator":
            r.stopped = False
        why = (e.detail or {}).get("reason") or (e.detail or {}).get("with") or ""
        text = f"{e.robot} {said}" + (f" {e.task}" if e.task else "") + (f": {why}" if why else "")
        self.note(e.t, e.event, text)

    def alive(self, ident: str, alive: bool) -> None:
        """A liveliness token came or went."""
        if (r := self.robots.get(ident)) is not None:
            r.alive = alive

    def control(self, command: str, c: Control) -> None:
        """A command on ``control/<command>``: the operator's, or control's reply or end."""
        if command == "tasks":  # what mission control accepted, as it tells the robots
            self._told(c)
            return
        if command in ("beat", "start", "contact"):
            return
        if command == "end":
            self.ended = c.reason or "ended"
            self.note(self.t, "end", f"mission ended: {self.ended}")
            return
        whom = c.robot or c.task or ("every robot" if command in ("stop", "release") else "")
        if command == "reply":
            self.note(self.t, "reply", f"control: {c.task or ''} {c.reason}".replace("  ", " "))
        else:
            why = f" ({c.reason})" if c.reason else ""
            self.note(self.t, "command", f"{c.sender}: {command} {whom}{why}".strip())

    def _told(self, c: Control) -> None:
        """A change mission control accepted: a zone closed or opened, a robot out or in."""
        r = self.robots.get(c.robot or "")
        if c.reason == "close" and c.zone is not None and c.polygon:
            self.zones[c.zone] = [list(p) for p in c.polygon]
        elif c.reason == "open" and c.zone is not None:
            self.zones.pop(c.zone, None)
        elif c.reason == "decommission" and r is not None:
            r.retired = c.mode or "reassign"
        elif c.reason == "recommission" and r is not None:
            r.retired = None

    def note(self, t: float, kind: str, text: str) -> None:
        """Add a line to the event log."""
        self.seq += 1
        self.log.append({"n": self.seq, "t": round(t, 2), "kind": kind, "text": text})

    # -- out ---------------------------------------------------------------------------
    def speed(self) -> float | None:
        """Simulated seconds per wall second since the first view (None: not yet measured)."""
        if self._first is None or self._wall - self._first[0] < MEASURED:
            return None
        return (self.t - self._first[1]) / (self._wall - self._first[0])

    def state_of(self, r: _Robot) -> str:
        """Its colour: depleted, lost, ended, joining, stopped, out, working or idle."""
        if r.charge is not None and r.charge <= 0.0:
            return "depleted"
        if r.alive is False:
            return "ended" if self.ended else "lost"
        if r.pose is None:
            return "joining"
        if r.stopped:
            return "stopped"
        if r.retired is not None and not r.task:
            return "out"  # out of service (one finishing its task shows working until done)
        return "working" if r.task else "idle"

    def frame(self) -> dict[str, Any]:
        """Every robot and task as the page draws them now."""
        robots = []
        for rid, r in self.robots.items():
            robots.append(
                {
                    "id": rid,
                    "state": self.state_of(r),
                    "pose": r.pose,
                    "t": r.t,
                    "v": round(r.v, 3) + 0.0,
                    "task": r.task,
                    "charge": r.charge,
                    "ahead": self._ahead(r),
                }
            )
        tasks = []
        for tid, k in self.tasks.items():
            waiting = self.t - k.waiting_since if k.waiting_since is not None else k.waited
            tasks.append(
                {
                    "id": tid,
                    "behavior": k.behavior,
                    "state": k.state,
                    "holder": k.holder,
                    "progress": k.progress,
                    "priority": k.priority,
                    "waiting": round(max(0.0, waiting), 1),
                }
            )
        speed = self.speed()
        return {
            "t": self.t,
            "speed": None if speed is None or not math.isfinite(speed) else round(speed, 2),
            "ended": self.ended,
            "zones": [{"id": z, "polygon": p} for z, p in self.zones.items()],
            "robots": robots,
            "tasks": tasks,
        }

    def _ahead(self, r: _Robot) -> list[list[float]]:
        """Points of its planned path from its newest state's time to the plan's end."""
        p = r.plan
        if p is None or r.pose is None or r.t >= p.t_end:
            return []
        xy = p.samples(np.linspace(max(r.t, p.t_start), p.t_end, AHEAD_POINTS))[:, :2]
        return [[round(float(x), 2), round(float(y), 2)] for x, y in xy]

    def log_since(self, n: int) -> list[dict[str, Any]]:
        """Event lines after number ``n``."""
        return [line for line in self.log if line["n"] > n]
