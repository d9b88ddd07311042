"""The field clock (``[mission] clock = "wall"``): a robot's own quanta on its own time.

In the lockstep a robot steps when mission control's clock tick says so. On the
field clock it steps every ``tick / speed`` wall seconds of its own monotonic
clock from when it heard ``control/start``: quantum k covers simulated time
((k-1)·tick, k·tick], whatever control does. No tick waits for anyone (there is
no acknowledgement and no promised message), so a robot that falls behind its
pace steps its quanta back to back until it has caught up. A robot held
(:mod:`cams.runtime.link`: paused, or its link lost) stands still, and its clock
with it.
"""

from __future__ import annotations

import time

from cams.net.messages import Clock


class FieldClock:
    """A robot's own clock: the next quantum and when it is due."""

    def __init__(self, tick: float, speed: float, k: int = 0):
        """``k``: the quanta already stepped (a restarted robot goes on from its last)."""
        self.tick, self.speed = tick, speed
        self.k = k  # quanta stepped
        self.stand()

    def stand(self) -> None:
        """Stand still until now: the next quantum is due a tick period from now (a hold)."""
        self.wall0 = time.monotonic() - self.k * self.tick / self.speed

    def wait(self) -> float:
        """Wall seconds until the next quantum is due (<= 0: due now)."""
        return self.wall0 + (self.k + 1) * self.tick / self.speed - time.monotonic()

    def late(self) -> float:
        """Wall seconds since the quantum last stepped was due (its lateness, once stepped)."""
        return time.monotonic() - (self.wall0 + self.k * self.tick / self.speed)

    def now(self) -> float:
        """Mission time on this clock now, between quanta too (a real body's control steps)."""
        return (time.monotonic() - self.wall0) * self.speed

    def next(self) -> Clock:
        """The next quantum, as a clock tick of this robot's own (``sent`` counts nothing)."""
        self.k += 1
        return Clock(tick=self.k, t=round(self.k * self.tick, 9), dt=self.tick, sent={})
