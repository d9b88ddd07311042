"""Mission control's books: the task ledger (from progress) and each robot's entry (from state).

Kept apart from :mod:`cams.runtime.mission_control` so the report can rebuild a
summary from a recording with the very same rules, and so that every robot node
trusts teammates' progress by the same rules (:class:`Holders`).
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Any

from cams.config.mission import Mission, TaskSpec
from cams.motion.segments import wrap_angle
from cams.net.messages import Activity, Event, Progress, State
from cams.runtime.blocked import BLOCKED, UNBLOCKED
from cams.runtime.lifecycle import FAULTS

#: A task's states in the summary (``state``): waiting on dependencies, free to start, held
#: by a robot, and its three ends: finished, canceled by the operator, failed with a reason.
QUEUED, READY, UNDERWAY = "queued", "ready", "underway"
COMPLETED, CANCELED, FAILED = "completed", "canceled", "failed"
HISTORY = 4  # activities kept per robot: enough to judge a progress sent just before a change
# id of a message -> (the message, the finishes its ``done`` credits to its sender): a host
# hands all its robots one decoded message, so the list is made once, not once per robot
_OWN_DONE: dict[int, tuple[Activity, tuple[str, ...]]] = {}
OWN_DONE_KEPT = 1024  # messages remembered before the memo starts again


class Holders:
    """Who holds which task, per each robot's latest activities: the rule for progress.

    Progress and completion count only from a robot of the mission that may run
    the task and whose latest activity at the progress's time names it. A robot
    that lets a task go in tick k may still report progress stamped at the start
    of tick k (the end of tick k-1): the activity just before that time counts too.
    """

    def __init__(self, mission: Mission):
        self.behaviors = {r.id: frozenset(r.behaviors) for r in mission.robots}
        self.capable: dict[str, set[str]] = {r: set() for r in self.behaviors}
        self.add(mission.tasks)
        self._heard: dict[str, deque[tuple[float, str | None]]] = {
            r: deque(maxlen=HISTORY) for r in self.capable
        }

    def add(self, tasks: Iterable[TaskSpec]) -> None:
        """Tasks of the mission (some added while it runs): who may run each."""
        for t in tasks:
            for r, behaviors in self.behaviors.items():
                if t.behavior in behaviors:
                    self.capable[r].add(t.id)

    def hear(self, a: Activity) -> None:
        """Note a robot's activity (one of the mission's robots: others are ignored)."""
        heard = self._heard.get(a.robot)
        if heard is not None:
            heard.append((a.t, a.task))

    def let_go(self, robot: str, t: float) -> None:
        """A robot lost (its token gone) holds nothing from ``t`` until it claims again."""
        heard = self._heard.get(robot)
        if heard is not None and heard and heard[-1][1] is not None:
            heard.append((t, None))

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

    def finish_refusal(self, a: Activity, task: str) -> str | None:
        """Why ``a``'s report of its own finish of ``task`` (``Activity.done``) must not count.

        A control that was away heard neither the claim nor the progress, so the
        finish counts from the finisher itself when it may run the task and no
        other robot's latest activity names it: no more than a robot can do with
        progress (claim, then finish), and never a teammate's task marked done.
        """
        if a.robot not in self.capable:
            return f"{a.robot!r} is not a robot of the mission"
        if task not in self.capable[a.robot]:
            return f"{a.robot!r} may not run task {task!r}"
        if others := [r for r, h in self._heard.items() if r != a.robot and h and h[-1][1] == task]:
            return f"{a.robot!r} reports finishing task {task!r}, which {others[0]!r} holds"
        return None

    def own_finishes(self, a: Activity, known: Iterable[str] = ()) -> list[str]:
        """The tasks ``a.done`` reports as the sender's own finishes that count.

        Tasks in ``known`` (already done for the receiver) are neither checked nor
        listed: every activity repeats all of its sender's finishes, so the common
        case is nothing new among the few the sender did itself.
        """
        new = [t for t in _own_done(a) if t not in known]
        return [task for task in new if self.finish_refusal(a, task) is None]


def _own_done(a: Activity) -> tuple[str, ...]:
    """The tasks ``a.done`` says its sender finished, sorted (the sender's own finishes)."""
    held = _OWN_DONE.get(id(a))
    if held is None or held[0] is not a:  # not this message: an id is reused once freed
        if len(_OWN_DONE) >= OWN_DONE_KEPT:
            _OWN_DONE.clear()
        own = tuple(sorted(t for t, (robot, _) in a.done.items() if robot == a.robot))
        held = _OWN_DONE[id(a)] = (a, own)
    return held[1]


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
    handovers: int = 0


_SAME = 1e-6  # s: state times this close are the same tick


class TaskLedger:
    """Task state from progress (``robot/<id>/progress/<task>``) and states: holders, ends.

    Progress counts only from the task's holder (:class:`Holders`). A holder is a
    robot that held the task for more than one tick: its states show the task at
    two ticks or more in a row, or (a robot reporting no active task in its
    state) it reported progress at two different times. A robot that claimed the
    task at the same instant as another and lost the tie (let go of it first) is
    no holder. ``handovers`` counts the times a holding stint began after a
    different robot's.
    """

    def __init__(self, mission: Mission):
        self.tasks: dict[str, TaskEntry] = {}
        self.depends: dict[str, tuple[str, ...]] = {}
        self.not_before: dict[str, float] = {}  # task → its earliest start (mission s)
        self.priority: dict[str, int] = {}  # task → its priority, as the operator last set it
        self.now = 0.0  # mission time, for not_before (control keeps it)
        self.ended: dict[str, tuple[str, str]] = {}  # task → (CANCELED or FAILED, why)
        self.holders = Holders(mission)
        self.add(mission.tasks)
        self._first: dict[str, dict[str, float]] = {}  # task → robot → first report time
        self._reports: dict[tuple[str, str], set[float]] = {}  # (task, robot) → report times
        self._on: dict[str, list[Any]] = {}  # robot → [task, first, last state time]
        self._stints: dict[str, list[tuple[float, float, str]]] = {}  # task → closed stints
        self.reporter: dict[str, str] = {}  # task → the robot whose progress counted last

    def add(self, tasks: Iterable[TaskSpec]) -> None:
        """Keep books on ``tasks`` too (added while the mission runs: ``cams task add``)."""
        tasks = list(tasks)
        for t in tasks:
            self.tasks[t.id] = TaskEntry(t.id, t.behavior)
            self.depends[t.id] = tuple(t.depends_on)
            self.not_before[t.id] = t.not_before
            self.priority[t.id] = t.priority
        self.holders.add(tasks)  # the mission's own are there already: a set keeps each once

    def take(self, message: Activity | Progress) -> str | None:
        """Apply an activity or a progress message; why it was refused, or None."""
        if isinstance(message, Activity):
            self.holders.hear(message)
            return self.catch_up(message)
        return self.update(message)

    def catch_up(self, a: Activity) -> str | None:
        """Credit the finishes an activity reports as the sender's own; why one is refused.

        The rule is :meth:`Holders.finish_refusal`. Finishes it relays from teammates
        are not credited: only the finisher speaks for itself.
        """
        for task, (robot, t) in sorted(a.done.items()):
            entry = self.tasks.get(task)
            if robot != a.robot or entry is None or (entry.done and entry.finished <= t):
                continue
            if why := self.holders.finish_refusal(a, task):
                return why
            self._credit(Progress(task=task, t=t, robot=robot, progress=1.0, done=True))
        return None

    def update(self, p: Progress) -> str | None:
        """Apply one progress message, or say why it does not count (never backwards)."""
        entry = self.tasks.get(p.task)
        if entry is None:
            return f"no task {p.task!r} in the mission"
        why = self.holders.refusal(p)
        if why:
            return why
        self._credit(p)
        return None

    def _credit(self, p: Progress) -> None:
        """Apply progress that counts: start, holders' first reports, progress, the finish."""
        entry = self.tasks[p.task]
        entry.started = p.t if entry.started is None else min(entry.started, p.t)
        # each holder once, ordered by when it first reported (ties by id, not by arrival)
        first = self._first.setdefault(p.task, {})
        first[p.robot] = min(first.get(p.robot, p.t), p.t)
        self._reports.setdefault((p.task, p.robot), set()).add(p.t)
        self.reporter[p.task] = p.robot
        entry.progress = max(entry.progress, min(max(p.progress, 0.0), 1.0))
        if p.done and (not entry.done or (p.t, p.robot) < (entry.finished, entry.done_by)):
            entry.done, entry.done_by, entry.finished = True, p.robot, p.t
            entry.progress = 1.0

    def held(self, s: State) -> None:
        """Follow one robot's active task through its states (in that robot's order)."""
        on = self._on.get(s.robot)
        if on is not None and on[0] == s.task:
            on[2] = s.t
            return
        if on is not None:
            self._stints.setdefault(on[0], []).append((on[1], on[2], s.robot))
            del self._on[s.robot]
        if s.task in self.tasks:
            self._on[s.robot] = [s.task, s.t, s.t]

    def _holding(self, task: str) -> list[tuple[float, str]]:
        """(start, robot) of every stint that held the task, in time order.

        A stint holds if it lasted more than one tick and did not lose a tie: a
        stint begun at the same instant as another robot's that outlasted it.
        """
        stints = list(self._stints.get(task, []))
        stints += [(on[1], on[2], r) for r, on in self._on.items() if on[0] == task]
        return sorted(
            (a, r)
            for a, b, r in stints
            if b - a > _SAME
            and not any(abs(a2 - a) <= _SAME and b2 > b for a2, b2, r2 in stints if r2 != r)
        )

    def _settle(self, entry: TaskEntry) -> None:
        """Holders and handovers of one task from its stints and reports."""
        stints = self._holding(entry.id)
        first = dict(self._first.get(entry.id, {}))
        for start, robot in stints:
            first[robot] = min(first.get(robot, start), start)
        seen = {r for _, _, r in self._stints.get(entry.id, [])}
        seen |= {r for r, on in self._on.items() if on[0] == entry.id}
        held = {r for _, r in stints} | {  # robots whose states never showed the task
            r for r in first if r not in seen and len(self._reports.get((entry.id, r), ())) > 1
        }
        entry.holders = sorted(held, key=lambda r: (first[r], r))
        changes = sum(a[1] != b[1] for a, b in zip(stints, stints[1:], strict=False))
        entry.handovers = changes if stints else max(0, len(entry.holders) - 1)

    def all_done(self) -> bool:
        """Whether every task is finished."""
        return all(e.done for e in self.tasks.values())

    def cancel(self, task: str | None, why: str) -> str | None:
        """The operator's cancel: the task ends ``canceled``; why it cannot, or None.

        Every task depending on it, directly or not, ends ``failed`` with the reason.
        """
        entry = self.tasks.get(task or "")
        if task is None or entry is None:
            return f"control/cancel: task: expected a task of the mission, found {task!r}"
        if (state := self.state(task)) in (COMPLETED, CANCELED, FAILED):
            return f"control/cancel: task {task!r} is {state} already"
        self.ended[task] = (CANCELED, why or "canceled by the operator")
        failing = [task]
        while failing:
            gone = failing.pop()
            for tid, deps in self.depends.items():
                if gone in deps and self.state(tid) not in (COMPLETED, CANCELED, FAILED):
                    self.ended[tid] = (FAILED, f"depends on {gone}, {self.ended[gone][0]}")
                    failing.append(tid)
        return None

    def settled(self) -> bool:
        """Whether every task has ended: completed, canceled or failed."""
        return all(e.done or e.id in self.ended for e in self.tasks.values())

    def ends(self) -> tuple[bool, str]:
        """Once :meth:`settled`: whether no task failed, and how the tasks ended."""
        counts = [self.state(t) for t in self.tasks]
        said = ", ".join(f"{counts.count(s)} {s}" for s in (COMPLETED, CANCELED, FAILED))
        failed = [f"{t} ({why})" for t, (s, why) in sorted(self.ended.items()) if s == FAILED]
        return not failed, f"every task ended: {said}" + "".join(f"; {f}" for f in failed)

    def tally(self) -> str:
        """How many tasks are in each state, e.g. ``3 completed, 1 underway``."""
        counts = [self.state(t) for t in self.tasks]
        states = (COMPLETED, CANCELED, FAILED, UNDERWAY, READY, QUEUED)
        return ", ".join(f"{counts.count(s)} {s}" for s in states if s in counts) or "no task"

    def state(self, task: str) -> str:
        """A task's state now (:data:`QUEUED` ... :data:`FAILED`).

        Queued: a dependency not done, or before its ``not_before`` (as of :attr:`now`).
        """
        entry = self.tasks[task]
        if entry.id in self.ended:  # a finish reported after the cancel came too late
            return self.ended[entry.id][0]
        if entry.done:
            return COMPLETED
        if self.on(task) is not None:
            return UNDERWAY
        waits = self.now < self.not_before[task] - 1e-9
        return QUEUED if waits or any(not self.tasks[d].done for d in self.depends[task]) else READY

    def on(self, task: str) -> str | None:
        """The robot whose newest states show ``task`` (its holder now), or None."""
        return next((r for r, on in self._on.items() if on[0] == task), None)

    def summary(self) -> list[dict[str, Any]]:
        """The ``tasks`` list of summary.json: each task's entry, ``state`` and ``reason``."""
        for e in self.tasks.values():
            self._settle(e)
        return [
            e.__dict__
            | {"holders": list(e.holders), "state": self.state(e.id)}
            | {"reason": self.ended.get(e.id, ("", ""))[1]}
            for e in self.tasks.values()
        ]


@dataclass
class RobotEntry:
    """What control knows about one robot, from its state messages and liveliness.

    ``member``: it is in the lockstep (control waits for its acknowledgement);
    ``lost_at``: simulated time it last left the lockstep (None while a member);
    ``min_separation`` and ``collisions``: from control's contacts (:mod:`cams.runtime.contact`).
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
    min_separation: float | None = None  # m, surface to the nearest teammate (None: never one)
    collisions: int = 0  # contacts it was in
    min_charge: float | None = None  # lowest state of charge its states showed (None: no battery)
    retired: str | None = None  # out of service (cams fleet decommission): reassign or finish
    stopped: bool = False  # held by the operator's all-stop, as its events say
    faults: list[dict[str, Any]] = field(default_factory=list)  # behaviour faults, as told
    blocked: dict[str, tuple[float, str]] = field(default_factory=dict)  # task -> (since, why)

    def update(self, s: State) -> None:
        """Keep the newest state, the tick it acknowledges and the closest approach."""
        if self.last is not None and s.tick < self.last.tick:
            return  # a late duplicate: never step back to an older state
        self.last = s
        self.acked = max(self.acked, s.tick)
        if s.clearance is not None:
            self.min_clearance = min(self.min_clearance, s.clearance)
        if s.charge is not None:
            low = self.min_charge
            self.min_charge = s.charge if low is None else min(low, s.charge)

    def heard(self, e: Event) -> None:
        """Follow its all-stop (``stopped`` until the operator's ``released``); keep its faults."""
        if e.event in FAULTS:  # a behaviour's exception or overlong step (cams.runtime.lifecycle)
            self.faults.append({"t": e.t, "event": e.event, "task": e.task, **(e.detail or {})})
        elif e.event in (BLOCKED, UNBLOCKED) and e.task is not None:  # cams.runtime.blocked
            self.blocked.pop(e.task, None)
            if e.event == BLOCKED:
                self.blocked[e.task] = (e.t, str((e.detail or {}).get("reason", "")))
        elif e.event == "stopped":
            self.stopped = True
        elif e.event == "released" and (e.detail or {}).get("by") == "operator":
            self.stopped = False

    def summary(self) -> dict[str, Any]:
        """The robot's entry in summary.json."""
        s = self.last
        return (
            {
                "id": self.id,
                "alive": self.alive if self.alive_at_end is None else self.alive_at_end,
                "distance": s.distance if s else 0.0,
                "energy": s.energy if s else 0.0,
                "replans": s.replans if s else 0,
                "takeovers": s.takeovers if s else 0,
                "final_pose": [*s.pose[:2], wrap_angle(s.pose[2])] if s else None,  # θ in (−π, π]
                "min_clearance": self.min_clearance if math.isfinite(self.min_clearance) else None,
                "min_separation": self.min_separation,
                "collisions": self.collisions,
            }
            | (self._battery() if s is not None and s.charge is not None else {})
            | ({"behavior_errors": self.faults} if self.faults else {})
        )

    def _battery(self) -> dict[str, Any]:
        """A robot with a battery: its lowest charge, charges, time on chargers, whether flat."""
        s = self.last
        assert s is not None
        return {
            "min_charge": self.min_charge,
            "charges": s.charges,
            "charging_time": s.charging_time,
            "depleted": s.depleted,
        }
