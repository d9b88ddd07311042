"""A robot's inbox of teammate team messages, taken in at fixed ticks in a fixed order.

Zenoh keeps order per key but not across subscribers, so a teammate's message
sent during tick k may arrive before tick k's clock does. Team messages
(activity, progress, obstacles) are therefore held and handed out only at the
first tick that starts after the tick they were sent in, sorted by (time,
sender, key, order on the key): what a robot knows when it steps never depends
on timing. Each clock tick says how many team messages every live robot had sent
by the end of the previous tick (``Clock.sent``), so the inbox also knows what is
still missing.

A message's time says which tick it was sent in: an activity carries the start
of its tick's quantum (the ALLIANCE decision it reports, so claims made at one
instant tie), progress and obstacles a time inside the quantum or at its end.
An activity stamped with the start of tick k is tick k's own, however early it
arrives; progress stamped with that instant belongs to tick k-1.
"""

from __future__ import annotations

from cams.net.bus import Inbound
from cams.net.messages import Activity, Clock, Obstacles, Progress


class TeamInbox:
    """Teammates' team messages not yet taken in, and the count taken in per teammate."""

    def __init__(self, robot_id: str):
        self.robot_id = robot_id
        self.applied: dict[str, int] = {}  # per teammate: team messages handed out
        self._pending: list[tuple[float, str, str, int, Inbound]] = []  # held, not handed out
        self._arrived: dict[str, int] = {}  # per key: messages arrived (zenoh orders a key)

    def hold(self, inbound: Inbound) -> bool:
        """Keep a teammate's team message for its tick; False for any other message."""
        msg = inbound.message
        if not isinstance(msg, Activity | Progress | Obstacles) or msg.robot == self.robot_id:
            return False
        n = self._arrived[inbound.key] = self._arrived.get(inbound.key, 0) + 1
        self._pending.append((msg.t, msg.robot, inbound.key, n, inbound))
        return True

    def missing(self, clock: Clock) -> list[str]:
        """Teammates whose messages promised by ``clock.sent`` have not all arrived."""
        due: dict[str, int] = dict(self.applied)
        for p in self._pending:
            if _before(p, clock):
                due[p[1]] = due.get(p[1], 0) + 1
        return [m for m, n in clock.sent.items() if m != self.robot_id and due.get(m, 0) < n]

    def due(self, clock: Clock) -> list[Inbound]:
        """Hand out every held message sent in an earlier tick than this one, in order."""
        due = sorted((p for p in self._pending if _before(p, clock)), key=lambda p: p[:4])
        self._pending = [p for p in self._pending if not _before(p, clock)]
        for _, robot, *_ in due:
            self.applied[robot] = self.applied.get(robot, 0) + 1
        return [p[4] for p in due]

    def welcome(self, clock: Clock, robots: list[str]) -> None:
        """Teammates (back) in the lockstep at ``clock``: count from what the tick promises.

        What a robot sent while it was cut off, or while this one was, cannot
        come, so waiting for it would cost every tick the hearing timeout. Call
        before :meth:`due`: afterwards every message of theirs the tick promises
        counts as taken in, the held ones that :meth:`due` hands out included
        (each was sent in an earlier tick, so the tick's counts include it).
        """
        for m in robots:
            if m == self.robot_id:
                continue
            held = sum(1 for p in self._pending if p[1] == m and _before(p, clock))
            self.applied[m] = clock.sent.get(m, 0) - held


def _before(held: tuple[float, str, str, int, Inbound], clock: Clock) -> bool:
    """Whether a held message was sent in a tick before ``clock``'s (see the module docstring).

    The slack (half a tick for an activity, a µs otherwise) absorbs float sums.
    """
    t, start = held[0], clock.t - clock.dt
    if isinstance(held[4].message, Activity):
        return t < start - 0.5 * clock.dt
    return t <= start + 1e-6
