"""A robot's place in mission control's lockstep, and how it comes back into it.

Each clock tick names the robots in the lockstep (``Clock.sent``). A robot not
named there does not step: it has been declared failed or lost (it hung, froze,
went mute or was cut off) and says ``rejoining`` so control takes it back. A
teammate that leaves the list counts as lost to ALLIANCE from that tick.

Control re-admits a robot with a ``robot/<id>/admit`` message for a tick. At
that tick the robot takes the ledger's task progress and, if it is a fresh
process (a restart after a crash), its last known state: pose, odometry,
energy and counters, so it resumes where it was, with no teleport and no
distance lost. A process that lived through the outage keeps its own state,
which is at least as new as control's. A control killed before it recorded the
robots' acknowledgements of a tick carries on, restarted, from an earlier tick:
until its clock comes to a tick the robot has not stepped, the robot answers
each tick it already stepped with its last acknowledgement, and steps none twice.
"""

from __future__ import annotations

import math
import time

from cams.net.messages import Admit, Clock

REJOIN_EVERY = 0.5  # wall seconds between two ``rejoining`` events of a robot outside


class Lockstep:
    """Membership of one robot: the last tick it stepped, its teammates, its admission."""

    def __init__(self, robot_id: str):
        self.robot_id = robot_id
        self.last_tick = 0  # 0: a fresh process that has not stepped yet
        self.members: set[str] = set()  # teammates in the lockstep at the last tick
        self.admit: Admit | None = None
        self.control_restarted = False  # control said it carries on from its recording
        self._said = -math.inf

    def take(self, admit: Admit) -> None:
        """Keep the newest admission of this robot."""
        if admit.robot == self.robot_id and (self.admit is None or admit.tick > self.admit.tick):
            self.admit = admit

    def member(self, clock: Clock) -> bool:
        """Whether this robot is to step ``clock``."""
        return self.robot_id in clock.sent

    def stepped(self, clock: Clock) -> None:
        """This robot stepped ``clock``: a tick up to it is not to be stepped again."""
        self.last_tick, self.control_restarted = clock.tick, False

    def repeats(self, clock: Clock) -> bool:
        """Whether a restarted control sent ``clock``, a tick this robot already stepped."""
        return self.control_restarted and 0 < clock.tick <= self.last_tick

    def returning(self, clock: Clock) -> bool:
        """Whether ``clock`` is this robot's first tick back (an admission must come)."""
        admitted = self.admit is not None and self.admit.tick == clock.tick
        return admitted or clock.tick != self.last_tick + 1

    def admission(self, clock: Clock) -> Admit | None:
        """The admission for ``clock``, if it came."""
        return self.admit if self.admit is not None and self.admit.tick == clock.tick else None

    def changes(self, clock: Clock) -> tuple[list[str], list[str]]:
        """Teammates that left and that came back with this tick (and remember who is in)."""
        now = set(clock.sent) - {self.robot_id}
        gone = sorted(self.members - now)
        back = sorted(now - self.members) if self.last_tick else []
        self.members = now
        return gone, back

    def say_rejoining(self, force: bool = False) -> bool:
        """Whether to send a ``rejoining`` event now (at most every REJOIN_EVERY s)."""
        now = time.monotonic()
        if not force and now - self._said < REJOIN_EVERY:
            return False
        self._said = now
        return True
