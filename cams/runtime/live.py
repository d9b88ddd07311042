"""Live progress of a running mission, drawn by the launcher from mission control's views.

The view must not slow the mission, yet ``state`` comes every tick from every
robot: a subscriber to them all costs the launcher, and control that routes to
it, about a tenth of a fleet's CPU. Control holds every robot's newest state and
the ledger anyway, so it publishes a :class:`cams.net.messages.View` of them four
times a wall second (``view``). :meth:`LiveView.subscribe` declares one zenoh
subscriber to it with a ring channel of one sample: zenoh keeps only the newest,
no Python code runs per sample, and :meth:`LiveView.refresh` decodes just that
newest view when it draws. The rare samples (liveliness, ``control/end``, and
``clock`` when the launcher injects faults) reach :meth:`LiveView.feed` through
the launcher's bus queue.

It draws at most every ``period`` wall seconds: on a terminal a compact block
redrawn in place four times a second, elsewhere (CI, a pipe) a plain block of
log lines every five seconds. ``benchmarks/live_overhead.py`` measures the cost.
"""

from __future__ import annotations

import shutil
import sys
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, TextIO

import zenoh

from cams.config.mission import Mission
from cams.net import messages
from cams.net.bus import CONTROL_ID, OPERATOR_ID, Bus, Inbound
from cams.net.messages import Clock, Control, View

TTY_PERIOD = 0.25  # wall seconds between redraws on a terminal
LOG_PERIOD = 5.0  # wall seconds between plain log blocks
MEASURED = 1.0  # wall seconds of clock before a speed-up is shown: less is noise
LOG_ROWS = 40  # lines a plain log block may take before robots fold per behaviour


@dataclass
class _Robot:
    alive: bool | None = None  # None until its liveliness token was seen
    task: str | None = None
    speed: float = 0.0
    t: float = 0.0  # simulated time of its newest state
    charge: float | None = None  # state of charge of a robot with a battery


@dataclass
class _Task:
    behavior: str
    progress: float = 0.0
    holder: str | None = None
    done: bool = False
    state: str = ""  # the ledger's: queued, ready, underway, completed, canceled, failed


#: Task states in the order a folded view lists them: what is happening now first.
BUSIEST = {"underway": 0, "ready": 1, "queued": 2, "failed": 3, "canceled": 4, "completed": 5}
ADDED = "(added)"  # the behaviour shown of a task added at run time (the view names none)


def spoken(command: str | None, msg: Control) -> str:
    """The line the view prints for an operator's command or control's reply ("": none)."""
    if command == "reply":
        if msg.sender != CONTROL_ID:
            return ""
        return f"  {msg.reason}" if msg.reason == "accepted" else f"  refused: {msg.reason}"
    if msg.sender != OPERATOR_ID or command in ("fault", None):  # faults: the launcher says
        return ""
    about = [msg.robot, msg.task, msg.zone, msg.mode, msg.priority, msg.reason]
    return f"operator: {command} " + " ".join(str(a) for a in about if a not in (None, ""))


class LiveView:
    """What a person watching ``cams run`` sees: robots, tasks, simulated time and speed-up.

    Args:
        mission: the mission being run (names every robot and task up front).
        out: where to draw.
        tty: whether ``out`` is a terminal (default: ask it).
        period: wall seconds between draws (default 0.25 on a terminal, 5 otherwise).
        clock: wall clock, for the speed-up and the throttle.
    """

    def __init__(
        self,
        mission: Mission,
        out: TextIO | None = None,
        *,
        tty: bool | None = None,
        period: float | None = None,
        clock: Callable[[], float] = time.monotonic,
    ):
        self.mission = mission
        self.out = out if out is not None else sys.stdout
        self.tty = self.out.isatty() if tty is None else tty
        self.period = period if period is not None else (TTY_PERIOD if self.tty else LOG_PERIOD)
        self._clock = clock
        self.robots = {r.id: _Robot() for r in mission.robots}
        self.tasks = {t.id: _Task(t.behavior) for t in mission.tasks}
        self.behavior_of = {t.id: t.behavior for t in mission.tasks}
        self._tick = mission.file.mission.tick + 1e-9
        self.sim_time = 0.0
        self.ended: str | None = None  # control/end's reason: robots then leave, not die
        self._first: tuple[float, float] | None = None  # (wall, sim) at the first tick
        self._wall = 0.0
        self._drawn_at: float | None = None
        self._lines = 0  # height of the last block drawn on a terminal
        self._newest: Any = None  # the ring-channel subscriber of control's views

    def subscribe(self, bus: Bus) -> None:
        """Declare the view's subscribers on ``bus`` (the newest-view ring and the rare keys)."""
        k = bus.keys
        self._newest = bus.session.declare_subscriber(k.view(), zenoh.handlers.RingChannel(1))
        bus.subscribe(k.control())
        bus.watch_liveliness(k.alive())

    def pull(self) -> None:
        """Take control's newest view, if one came."""
        sample = None if self._newest is None else self._newest.try_recv()
        if sample is None:
            return
        try:
            message = messages.decode("view", sample.payload.to_bytes())
        except messages.MalformedMessage:
            return  # nothing to draw from: the view keeps what it had
        self.feed(Inbound(str(sample.key_expr), "view", None, message, time.time()))

    def feed(self, inbound: Inbound | None) -> None:
        """Take in one polled sample (None, or anything the view does not show, is ignored)."""
        if inbound is None:
            return
        msg = inbound.message
        if isinstance(msg, View):
            for rid, seen in msg.robots.items():
                if (r := self.robots.get(rid)) is not None:
                    r.task, r.speed, r.t, r.charge = seen.task, seen.v, seen.t, seen.charge
            for tid, entry in msg.tasks.items():
                t = self.tasks.setdefault(tid, _Task(ADDED))  # cams task add: new ones come
                t.progress, t.holder, t.done = entry.progress, entry.holder, entry.done
                t.state = entry.state
            self._at(msg.t)
        elif isinstance(msg, Clock):
            self._at(msg.t)
        elif isinstance(msg, Control) and inbound.ident in ("end", "abort"):
            self.ended = self.ended or msg.reason or inbound.ident
        elif isinstance(msg, Control) and (told := spoken(inbound.ident, msg)):
            self.say(f"t={self.sim_time:.1f} s {told}")  # an operator's command, its answer
        elif inbound.kind == "alive" and inbound.ident in self.robots:
            self.robots[inbound.ident].alive = bool(inbound.alive)

    def _at(self, t: float) -> None:
        """Simulated time ``t`` was seen now."""
        if t > self.sim_time:
            self.sim_time = t
            self._wall = self._clock()
            if self._first is None:
                self._first = (self._wall, t)

    def speedup(self) -> float | None:
        """Simulated seconds per wall second since the first tick, once measured over MEASURED."""
        if self._first is None or self._wall - self._first[0] < MEASURED:
            return None
        return (self.sim_time - self._first[1]) / (self._wall - self._first[0])

    def lines(self) -> list[str]:
        """The view as text lines: a header, a line per robot and per task, folded to fit."""
        rate = self.speedup()
        pace = (
            f"{rate:.1f}x real time"
            if rate is not None
            else "measuring speed"
            if self._first is not None
            else "waiting for the clock"
        )
        out = [
            f"{self.mission.id}: t = {self.sim_time:8.1f} s simulated ({pace})"
            + (f", ended: {self.ended}" if self.ended else "")
        ]
        rows = self._rows()
        robots = [self._robot_line(rid, r) for rid, r in self.robots.items()]
        tasks = [self._task_line(tid, t) for tid, t in self.tasks.items()]
        if 1 + len(robots) + len(tasks) > rows:
            robots = self._folded()
        if 1 + len(robots) + len(tasks) > rows:
            tasks = self._folded_tasks()
        out += robots + tasks
        if len(out) > rows:  # still too tall: the busiest lines, and how many more there are
            out = out[: max(1, rows - 1)] + [f"  ... {len(out) - max(1, rows - 1)} more lines"]
        return out

    @staticmethod
    def _task_line(tid: str, t: _Task) -> str:
        state = "done" if t.done else f"{100 * t.progress:3.0f}%"
        holder = t.holder or "-"
        return f"  task  {tid:<20} {t.behavior:<14} {state:>5} {t.state:<9} held by {holder}"

    def _folded_tasks(self) -> list[str]:
        """One line per task state and behaviour when a line per task won't fit, busiest first."""
        groups: dict[tuple[str, str], list[_Task]] = {}
        for t in self.tasks.values():
            state = "completed" if t.done else t.state or "ready"
            groups.setdefault((state, t.behavior), []).append(t)
        out = []
        for state, behavior in sorted(groups, key=lambda g: (BUSIEST.get(g[0], 9), g[1])):
            members = groups[(state, behavior)]
            mean = 100 * sum(1.0 if t.done else t.progress for t in members) / len(members)
            held = sorted({t.holder for t in members if t.holder and not t.done})
            by = f", held by {', '.join(held[:4])}" + (" ..." if len(held) > 4 else "")
            out.append(
                f"  tasks {behavior:<16} {state:<9} {len(members):3d}, mean {mean:3.0f}%"
                + (by if held else "")
            )
        return out

    def _state(self, r: _Robot) -> str:
        if r.alive is False and self.ended and r.t >= self.sim_time - self._tick:
            return "ended"  # worked to the last tick and left on control/end
        if r.alive is False and r.charge is not None and r.charge <= 0.0:
            return "depleted"  # its battery went flat: it stopped dead
        return {None: "joining", True: "alive", False: "DEAD"}[r.alive]

    def _robot_line(self, rid: str, r: _Robot) -> str:
        doing = f"{self.behavior_of.get(r.task, '?')}/{r.task}" if r.task else "idle"
        speed = round(r.speed, 2) + 0.0  # never "-0.00"
        charge = f"  charge {100 * r.charge:3.0f}%" if r.charge is not None else ""
        return f"  robot {rid:<12} {self._state(r):<7} {doing:<28} {speed:5.2f} m/s{charge}"

    def _folded(self) -> list[str]:
        """One line per behaviour (and one for idle robots) when a line per robot won't fit."""
        groups: dict[str, list[_Robot]] = {}
        for r in self.robots.values():
            groups.setdefault(self.behavior_of.get(r.task, "?") if r.task else "idle", []).append(r)
        out = []
        for name in sorted(groups, key=lambda g: (g == "idle", g)):
            members = groups[name]
            states = Counter(self._state(r) for r in members)
            mean = sum(r.speed for r in members) / len(members)
            counts = ", ".join(f"{n} {s}" for s, n in sorted(states.items()))
            out.append(f"  robots {name:<16} {len(members):3d} ({counts}), mean {mean:4.2f} m/s")
        return out

    def _rows(self) -> int:
        """Lines the view may take: the terminal's height, or LOG_ROWS for log blocks."""
        return shutil.get_terminal_size().lines - 1 if self.tty else LOG_ROWS

    def refresh(self) -> bool:
        """Draw if ``period`` has passed since the last draw; whether it drew."""
        now = self._clock()
        if self._drawn_at is not None and now - self._drawn_at < self.period:
            return False
        self.pull()
        self.draw(now)
        return True

    def draw(self, now: float | None = None) -> None:
        """Draw the view now: in place on a terminal, as appended log lines otherwise."""
        self._drawn_at = self._clock() if now is None else now
        lines = self.lines()
        if self.tty:
            up = f"\x1b[{self._lines}F" if self._lines else ""
            width = shutil.get_terminal_size().columns - 1  # a wrapped line would break "up"
            self.out.write(up + "".join(f"{line[:width]}\x1b[K\n" for line in lines) + "\x1b[J")
            self._lines = len(lines)
        else:
            self.out.write("\n".join(["live: " + lines[0], *lines[1:]]) + "\n")
        self.out.flush()

    def say(self, line: str) -> None:
        """Print a line of its own (e.g. a fault injected) above the view, not into it."""
        if self.tty and self._lines:
            self.out.write(f"\x1b[{self._lines}F\x1b[J")
            self._lines = 0
        self.out.write(line + "\n")
        self.out.flush()
        if self.tty:
            self.draw()

    def close(self) -> None:
        """Draw the final state once more and undeclare the view's subscribers."""
        self.pull()
        self.draw()
        if self._newest is not None:
            self._newest.undeclare()
            self._newest = None
