"""Mission control's waits on the network, each said in a line once it lasts.

No process waits without saying for what and how long: control waits for its
robots to join, for every live robot's acknowledgement of a tick (and each
team message it promised), and, with no robot left, for one to come back. Once
a wait has lasted :data:`SAY_WAIT` wall seconds a warning names whom it waits
for, how long so far and the timeout, and again every ``5 * SAY_WAIT`` seconds.
"""

from __future__ import annotations

import logging
import time
from typing import Any

log = logging.getLogger("cams.control")
SAY_WAIT = 2.0  # wall seconds of a wait before a line says so


class Said:
    """When a wait that began now is next to be told."""

    def __init__(self) -> None:
        self.began = time.monotonic()
        self._due = self.began + SAY_WAIT

    @property
    def waited(self) -> float:
        """Wall seconds since the wait began."""
        return time.monotonic() - self.began

    def due_in(self) -> float:
        """Wall seconds until the next line is due."""
        return max(0.0, self._due - time.monotonic())

    def tell(self, what: str, *args: Any) -> None:
        """Log ``what % args`` if a line is due."""
        if time.monotonic() >= self._due:
            log.warning(what, *args)
            self._due = time.monotonic() + 5 * SAY_WAIT


class Waits:
    """The waits of :class:`cams.runtime.mission_control.MissionControl` (a mixin of it)."""

    robots: dict[str, Any]
    wait_for: dict[str, bool]
    join_timeout: float
    ack_timeout: float
    rejoin_grace: float
    aborted: str | None
    tick: int
    t: float
    recorder: Any
    _admit: set[str]

    def _await_join(self) -> str | None:
        """Wait for every robot (and ``wait_for``) to join; why the mission cannot start."""
        said = Said()
        while missing := [r.id for r in self.robots.values() if not r.joined] + [
            i for i, here in self.wait_for.items() if not here
        ]:
            if self.aborted:
                return self.aborted
            if said.waited > self.join_timeout:
                who = ", ".join(missing)
                return f"robots did not join within {self.join_timeout:g} s: {who}"
            said.tell(
                "waiting for %s to join: %.0f s of %g",
                ", ".join(missing),
                said.waited,
                self.join_timeout,
            )
            self._pump(0.05)
        return None

    def _await_acks(self) -> None:
        """Wait for this tick's acknowledgements; a robot silent for ``ack_timeout`` fails."""
        said = Said()
        while late := self._late():
            left = self.ack_timeout - said.waited
            if left <= 0:
                for r in self._live():
                    if r.acked < self.tick:
                        why = (
                            f"no acknowledgement of tick {self.tick} within {self.ack_timeout:g} s"
                        )
                        self._fail(r, why)
                if short := [rid for rid in late if self.robots[rid].acked >= self.tick]:
                    log.warning(
                        "tick %d (t=%.2f s): not every team message from %s within %g s; going on",
                        self.tick,
                        self.t,
                        ", ".join(short),
                        self.ack_timeout,
                    )
                break
            said.tell(
                "tick %d (t=%.2f s) waits for %s: %.0f s of %g (--ack-timeout)",
                self.tick,
                self.t,
                ", ".join(late),
                said.waited,
                self.ack_timeout,
            )
            self._take(min(left, max(said.due_in(), 0.05)))
        self.recorder.flush()

    def _await_return(self) -> bool:
        """With no robot left, wait up to ``rejoin_grace`` for one to come back."""
        said = Said()
        while not any(self.robots[r].alive for r in self._admit) and not self.aborted:
            left = self.rejoin_grace - said.waited
            if left <= 0:
                return False
            said.tell(
                "no robot is alive: waiting for one to come back, %.0f s of %g",
                said.waited,
                self.rejoin_grace,
            )
            self._take(min(left, 0.5))
        self.recorder.flush()
        return True
