"""Whether a decoded bus message makes sense for this mission, before anyone acts on it.

The codec (:mod:`cams.net.messages`) guarantees shapes and ranges; only the
receiver knows the mission. A message that decodes but names a robot or a task
the mission does not have, points at cells off the grid, or is a clock that does
not advance by exactly one tick of the mission is nonsense: the robot node and
mission control drop it, count it in ``dropped_malformed`` and log it once per
key (:meth:`cams.net.bus.Bus.drop`), and carry on.

Whether the robot a message names is the one that sent it is not checked here
(that is the bus's authentication, not the message's sense).
"""

from __future__ import annotations

import math

from cams.config.mission import Mission
from cams.net.bus import Inbound
from cams.net.messages import Activity, Clock, Message, Obstacles


class Sense:
    """The ids, grid and tick of one mission, to check decoded messages against."""

    def __init__(self, mission: Mission, grid: tuple[int, int] | None = None):
        self.robots = frozenset(r.id for r in mission.robots)
        self.tasks = frozenset(t.id for t in mission.tasks)
        self.grid = grid  # (rows, cols) of the elevation grid, if the receiver has one
        self.tick = mission.file.mission.tick

    def nonsense(self, inbound: Inbound, after: int | None = None) -> str | None:
        """Why ``inbound`` makes no sense, or None when it does.

        Args:
            inbound: a decoded message (liveliness changes always make sense); one
                :meth:`vouch` passed is not checked again, but for its tick.
            after: the last clock tick the receiver took (0 before the first); a clock
                must be the next one. None: any tick whose time and length agree.
        """
        msg = inbound.message
        if msg is None:
            return None
        why = None if inbound.sound else self._content(msg)
        if why is None and isinstance(msg, Clock) and after is not None and msg.tick != after + 1:
            why = f"clock tick {msg.tick} after tick {after}: expected tick {after + 1}"
        return why

    def vouch(self, inbound: Inbound) -> None:
        """Check what does not depend on the receiver once, for every robot of a host.

        One that fails is left to each robot's own check, to drop and count.
        """
        msg = inbound.message
        inbound.sound = msg is not None and self._content(msg) is None

    def _content(self, msg: Message) -> str | None:
        """Why a message makes no sense in this mission, whoever receives it."""
        why = self._ids(msg)
        if why is None and isinstance(msg, Obstacles) and self.grid is not None:
            rows, cols = self.grid
            off = next(((r, c) for r, c in msg.cells if r >= rows or c >= cols), None)
            if off is not None:
                why = f"cell {list(off)} is off the {rows} x {cols} grid"
        if why is None and isinstance(msg, Clock):
            why = self._clock(msg)
        return why

    def _ids(self, msg: Message) -> str | None:
        robot = getattr(msg, "robot", None)
        if robot is not None and robot not in self.robots:
            return f"robot {robot!r} is not in the mission"
        task = getattr(msg, "task", None)
        if task is not None and task not in self.tasks:
            return f"task {task!r} is not in the mission"
        if isinstance(msg, Activity):
            if stray := _stray(msg.motivation, self.tasks):
                return f"motivation for task {stray!r}, which is not in the mission"
            if stray := _stray(msg.done, self.tasks):
                return f"finish of task {stray!r}, which is not in the mission"
        if isinstance(msg, Clock) and (stray := _stray(msg.sent, self.robots)):
            return f"sent count of robot {stray!r}, which is not in the mission"
        return None

    def _clock(self, clock: Clock) -> str | None:
        if not math.isclose(clock.dt, self.tick, rel_tol=1e-9):
            return f"clock dt {clock.dt:g}: expected the mission's tick {self.tick:g}"
        if not math.isclose(clock.t, clock.tick * self.tick, rel_tol=1e-9, abs_tol=1e-9):
            return f"clock t {clock.t:g} at tick {clock.tick}: expected {clock.tick * self.tick:g}"
        return None


def _stray(ids: dict[str, object], known: frozenset[str]) -> str | None:
    """The first key of ``ids`` not in ``known`` (the common case, none, checked in C)."""
    if known.issuperset(ids):
        return None
    return next(k for k in ids if k not in known)
