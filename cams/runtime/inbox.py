"""A robot's inbox of teammate team messages, taken in at fixed ticks in a fixed order.

Zenoh keeps order per key but not across subscribers, so a teammate's message
sent during tick k may arrive before tick k's clock does. Team messages
(activity, progress, obstacles) are therefore held and handed out only at the
first tick that starts after the tick they were sent in, sorted by (time,
sender, key, order on the key): what a robot knows when it steps never depends
on timing. Each clock tick says how many team messages every live robot had sent
by the end of the previous tick (``Clock.sent``), and each team message carries
its number in its sender's count (``n``), so the inbox knows which are still
missing. Counting by number, not by arrival, keeps a forgery on a teammate's own
key (on a plain bus anyone can publish there) from standing in for a message
that has not come: one without a number, or with one already held, is refused.

A message's time says which tick it was sent in: an activity carries the start
of its tick's quantum (the ALLIANCE decision it reports, so claims made at one
instant tie), progress and obstacles a time inside the quantum or at its end.
An activity stamped with the start of tick k is tick k's own, however early it
arrives; progress stamped with that instant belongs to tick k-1.
"""

from __future__ import annotations

from collections.abc import Callable

from cams.net.bus import Inbound
from cams.net.messages import Activity, Clock, Obstacles, Progress

TEAM = (Activity, Progress, Obstacles)  # the messages held for their tick


class Numbering:
    """Which of each robot's numbered team messages have come: all up to a floor, some above.

    Shared by a robot's inbox and by mission control, which both wait for what a
    clock tick's ``sent`` promises, and count by number rather than by arrival.
    """

    def __init__(self) -> None:
        self._floor: dict[str, int] = {}  # per robot: numbers up to it are no longer awaited
        self._above: dict[str, set[int]] = {}  # per robot: numbers come above the floor

    def floor(self, robot: str) -> int:
        """Every message of ``robot`` numbered up to this has come (or is no longer awaited)."""
        return self._floor.get(robot, 0)

    def come(self, robot: str, n: int) -> str | None:
        """Note message ``n`` of ``robot``; why it cannot count (no number, or twice), or None."""
        if n == 0 or n in self._above.get(robot, ()):
            return "without its number" if n == 0 else f"numbered {n} twice"
        floor = self._floor.get(robot, 0)
        if n == floor + 1 and not self._above.get(robot):  # the next in a row
            self._floor[robot] = n
        elif n > floor:  # a late one (at or under the floor) is awaited by nobody
            self._above.setdefault(robot, set()).add(n)
            self.rise(robot, floor)
        return None

    def rise(self, robot: str, floor: int) -> None:
        """Set a robot's floor, then raise it over every number come in a row above it."""
        above = {k for k in self._above.get(robot, ()) if k > floor}
        while floor + 1 in above:
            floor += 1
            above.remove(floor)
        self._floor[robot], self._above[robot] = floor, above


class TeamInbox:
    """Teammates' team messages not yet taken in, and which of their numbers have come."""

    def __init__(self, robot_id: str):
        self.robot_id = robot_id
        self.numbers = Numbering()
        self._pending: list[tuple[float, str, str, int, Inbound]] = []  # held, not handed out
        self._arrived: dict[str, int] = {}  # per key: messages arrived (zenoh orders a key)

    def hold(self, inbound: Inbound, refuse: Callable[[str, str], None]) -> bool:
        """Keep a teammate's team message for its tick; False for any other message.

        One without its number, or with a number already come, is refused instead
        (``refuse(key, why)``): it cannot be counted.
        """
        msg = inbound.message
        if not isinstance(msg, TEAM) or msg.robot == self.robot_id:
            return False
        if why := self.numbers.come(msg.robot, msg.n):
            refuse(inbound.key, f"a team message from {msg.robot!r} {why}")
            return True
        n = self._arrived[inbound.key] = self._arrived.get(inbound.key, 0) + 1
        self._pending.append((msg.t, msg.robot, inbound.key, n, inbound))
        return True

    def missing(self, clock: Clock) -> list[str]:
        """Teammates whose messages promised by ``clock.sent`` have not all arrived."""
        return [
            m for m, n in clock.sent.items() if m != self.robot_id and self.numbers.floor(m) < n
        ]

    def due(self, clock: Clock) -> list[Inbound]:
        """Hand out every held message sent in an earlier tick than this one, in order."""
        due, held = [], []
        for p in self._pending:
            (due if _before(p, clock) else held).append(p)
        self._pending = held
        return [p[4] for p in sorted(due, key=lambda p: p[:4])]

    def welcome(self, clock: Clock, robots: list[str]) -> None:
        """Teammates (back) in the lockstep at ``clock``: await none of what they sent before.

        What a robot sent while it was cut off, or while this one was, cannot
        come, so waiting for it would cost every tick the hearing timeout. What
        of it is held is still handed out by :meth:`due`.
        """
        for m in robots:
            if m == self.robot_id:
                continue
            self.numbers.rise(m, max(self.numbers.floor(m), clock.sent.get(m, 0)))


def _before(held: tuple[float, str, str, int, Inbound], clock: Clock) -> bool:
    """Whether a held message was sent in a tick before ``clock``'s (see the module docstring).

    The slack (half a tick for an activity, a µs otherwise) absorbs float sums.
    """
    t, start = held[0], clock.t - clock.dt
    if isinstance(held[4].message, Activity):
        return t < start - 0.5 * clock.dt
    return t <= start + 1e-6
