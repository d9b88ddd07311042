"""Mission control on the field clock (``[mission] clock = "wall"``): beats and admissions.

The robots keep their own time (:mod:`cams.runtime.field_clock`), so control
publishes no clock: it records, keeps the ledger, looks for contacts and ends the
mission by the usual rules. What the robots still need from it:

* a heartbeat, ``control/beat``, every :data:`~cams.runtime.link.BEAT_PERIOD` wall
  seconds and at once when the operator pauses or resumes: hearing anyone proves a
  robot's link, and the beat's ``reason`` says whether the team is paused
  (:data:`~cams.runtime.link.PAUSED`; :mod:`cams.runtime.link`). Beats are not
  recorded: they say nothing the operator's recorded commands do not.
* an admission, ``robot/<id>/admit``, for a robot whose token came back after it
  had joined (and for every robot alive when control itself resumes): its newest
  state and the ledger's progress, again at every beat until a state of that
  robot says it took it. A fresh process (a restart) goes on from that state; one
  that lived through the outage keeps its own.
"""

from __future__ import annotations

import math
import time

from cams.config.mission import Mission
from cams.net.bus import CONTROL_ID, Bus, Keys
from cams.net.messages import Control
from cams.runtime.ledger import RobotEntry
from cams.runtime.link import BEAT_PERIOD, PAUSED


class FieldControl:
    """The field clock's part of :class:`cams.runtime.mission_control.MissionControl`."""

    mission: Mission
    bus: Bus
    keys: Keys
    robots: dict[str, RobotEntry]
    speed: float
    rejoin_grace: float
    paused: bool
    resumed: bool
    t: float
    _admit: set[str]
    _touched: float

    def _run_wall(self) -> tuple[str, str]:
        """Record, keep the ledger and beat until the mission ends."""
        alone: float | None = None  # wall time the last robot left
        tick = self.mission.file.mission.tick
        look = min(0.05, max(0.005, tick / self.speed))  # wall s: a look for contacts a tick
        if self.resumed:  # the robots' processes may be new: each takes its last state
            self._admit.update(r.id for r in self.robots.values() if r.alive)
        beat, said = -math.inf, self.paused
        while (end := self._ended()) is None:
            if self._live() or self.paused:
                alone = None
            elif alone is None:
                alone = time.monotonic()
            elif time.monotonic() - alone > self.rejoin_grace:
                return self._none_back()
            if time.monotonic() >= beat + BEAT_PERIOD or self.paused != said:
                beat, said = time.monotonic(), self.paused
                self._beat()
            self._pump(look)
            if self.t >= self._touched + tick - 1e-9:
                self._touched = self.t
                self.touch()
        return end

    def _beat(self) -> None:
        """Admit the robots still to take their state, then say the team is here."""
        for rid in sorted(self._admit):
            last = self.robots[rid].last
            self.bus.put(self.keys.admit(rid), self._admission(rid, last.tick + 1 if last else 1))
        reason = PAUSED if self.paused else ""
        self.bus.put(self.keys.control("beat"), Control(sender=CONTROL_ID, t=self.t, reason=reason))
