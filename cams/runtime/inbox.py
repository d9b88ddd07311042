"""A robot's inbox of teammate team messages, taken in at fixed ticks in a fixed order.

Zenoh keeps order per key but not across subscribers, so a teammate's message
sent during tick k may arrive before tick k's clock does. Team messages
(activity, progress, obstacles) are therefore held and handed out only at the
first tick that starts after they were sent, sorted by (time, sender, key,
order on the key): what a robot knows when it steps never depends on timing.
Each clock tick says how many team messages every live robot had sent by the end
of the previous tick (``Clock.sent``), so the inbox also knows what is still
missing.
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
        t0 = _start(clock)
        due: dict[str, int] = dict(self.applied)
        for t, robot, *_ in self._pending:
            if t <= t0:
                due[robot] = due.get(robot, 0) + 1
        return [m for m, n in clock.sent.items() if m != self.robot_id and due.get(m, 0) < n]

    def due(self, clock: Clock) -> list[Inbound]:
        """Hand out every held message sent at or before the start of this tick, in order."""
        t0 = _start(clock)
        due = sorted((p for p in self._pending if p[0] <= t0), key=lambda p: p[:4])
        self._pending = [p for p in self._pending if p[0] > t0]
        for _, robot, *_ in due:
            self.applied[robot] = self.applied.get(robot, 0) + 1
        return [p[4] for p in due]

    def welcome(self, clock: Clock, robots: list[str]) -> None:
        """Teammates (back) in the lockstep at ``clock``: count from what the tick promises.

        What a robot sent while it was cut off, or while this one was, cannot
        come, so waiting for it would cost every tick the hearing timeout. Call
        before :meth:`due`: afterwards every message of theirs the tick
        promises counts as taken in, plus any of this very tick, stamped with its
        start, that came early (the next tick's counts include those).
        """
        t0 = _start(clock)
        for m in robots:
            if m == self.robot_id:
                continue
            due_now = [p[0] for p in self._pending if p[1] == m and p[0] <= t0]
            this_tick = sum(1 for t in due_now if t > t0 - 2e-6)
            self.applied[m] = clock.sent.get(m, 0) - len(due_now) + this_tick


def _start(clock: Clock) -> float:
    """The start of the tick's quantum (with a µs of slack for float sums)."""
    return clock.t - clock.dt + 1e-6
