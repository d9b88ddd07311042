"""What holds a robot: a pause and a lost link (on the field clock), and an all-stop.

On the field clock (``[mission] clock = "wall"``) no clock of mission control's
paces the robots, so nothing stops them by withholding a tick. Three things hold one:

* **A pause.** The operator's ``control/pause`` stops every robot until its
  ``control/resume``. Mission control hears it and says so in each heartbeat
  (``control/beat``, every :data:`BEAT_PERIOD` wall seconds, ``reason``
  :data:`PAUSED`), so a robot that joins or comes back mid-pause, or missed the
  command, is held too. The robots also take the operator's commands as they come
  (a pause reaches them with mission control away); a beat that does not say
  :data:`PAUSED` ends a pause only once a beat has said it, so a beat sent before
  control heard the pause cannot end it.
* **A lost link.** A robot that hears nobody (no beat, no teammate, no operator)
  for ``[mission] lost_link_timeout`` wall seconds can be neither paused nor told
  anything, so it holds (``link_lost``). Anything heard again is ``link_back``;
  it drives on after the operator's ``control/release`` naming it (or every
  robot, ``robot`` nil) with ``[mission] lost_link = "hold"``, or by itself once
  the link is back with ``"resume"`` (``released``, detail ``by``, no task: ALLIANCE's
  ``released`` of a task always names one).
* **An all-stop.** The operator's ``control/stop`` naming the robot (or every robot,
  ``robot`` nil) holds it (``stopped``, detail ``by``) until the same ``control/release``
  that ends a lost-link hold. It holds in the lockstep too
  (:meth:`cams.runtime.robot_process.RobotProcess.tick`): there the clock goes on, and
  the robot acknowledges each tick standing, its behaviour not stepped and its ALLIANCE
  not updated. It keeps its claim and broadcasts it as usual; teammates see a robot
  making no progress, as of any slow one, so a stop longer than their patience
  (``[alliance] tau`` and the estimates) lets one take its task over by ALLIANCE's rule.

Held, a robot sends its driver zero velocity at once and at every tick period,
reports where it stands, and its field clock stands still
(:meth:`cams.runtime.field_clock.FieldClock.stand`): no quantum is stepped, so the
mission's time stands still with a paused team, and a robot held alone takes up
its trajectory where it stopped.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from typing import Any

from cams.config.mission import MissionInfo
from cams.net.bus import CONTROL_ID, OPERATOR_ID, Inbound

log = logging.getLogger("cams.robot")

BEAT_PERIOD = 0.25  # wall seconds between two of mission control's heartbeats
PAUSED = "paused"  # a heartbeat's reason while the team is paused
#: What robots send (their own, delivered back to their session, proves nothing).
ROBOT_KINDS = ("state", "activity", "progress", "obstacles", "event", "plan")


class Link:
    """One robot's word from the team: whether it is paused, and whether it hears anyone."""

    def __init__(self, robot_id: str, info: MissionInfo, emit: Callable[..., Any]):
        self.robot_id = robot_id
        self.timeout = info.lost_link_timeout
        self.every = min(1.0, self.timeout / 4)  # wall s: the robot asks at least this often
        self.resume = info.lost_link == "resume"
        self.emit = emit  # the node's event queue
        self.heard = time.monotonic()  # when another process was last heard
        self.looked = self.heard  # when the robot last asked (it listens between asks)
        self.watching = False  # the watch runs with the field clock
        self.paused = False
        self.told = False  # paused by the operator: a beat ends it only once one said PAUSED
        self.begun = False  # a beat of a mission at t = 0: a start now, not one long made
        self.lost = False  # nobody heard for the timeout
        self.held = False  # held for a lost link, until released
        self.stopped = False  # the operator's all-stop, until released

    def watch(self) -> None:
        """Watch the link from now (the robot's field clock starts)."""
        self.watching, self.heard = True, time.monotonic()
        self.looked = self.heard

    def holds(self, quiet: bool = True) -> bool:
        """Whether the robot is to stand: paused, or held for a link lost (noticed here).

        Silence counts only while the robot listens: ``quiet`` says nothing waits to be
        read, and a robot that did not ask for half the timeout (it asks every
        :attr:`every`; a long step, a freeze, SIGSTOP) starts counting again, since what
        came meanwhile may not be read yet.
        """
        now = time.monotonic()
        if now - self.looked > self.timeout / 2:
            self.heard = max(self.heard, now)
        self.looked = now
        silent = now - self.heard
        if quiet and self.watching and not self.lost and silent > self.timeout:
            self.lost = self.held = True
            log.warning("link lost: nothing heard for %.1f s; holding", silent)
            self.emit("link_lost", silent=round(silent, 3))
        return self.paused or self.held or self.stopped

    def hear(self, inbound: Inbound) -> None:
        """Take note of a message: one from another process proves the link."""
        if not self._from_others(inbound):
            return
        self.heard = time.monotonic()
        if self.lost:
            self.lost = False
            log.warning("link back")
            self.emit("link_back")
            if self.resume:
                self._release("link")
        msg = inbound.message
        if inbound.kind != "control" or msg is None:
            return
        sender = getattr(msg, "sender", None)
        if inbound.ident == "beat" and sender == CONTROL_ID:
            said = getattr(msg, "reason", "") == PAUSED
            self.begun = self.begun or getattr(msg, "t", None) == 0.0
            self.told = self.told and not said
            if not self.told:
                self._pause(said, "mission control")
        elif inbound.ident in ("pause", "resume") and sender == OPERATOR_ID:
            self.told = inbound.ident == "pause"
            self._pause(self.told, "the operator")
        elif inbound.ident in ("stop", "release") and sender == OPERATOR_ID:
            if getattr(msg, "robot", None) in (None, self.robot_id):
                self._order(inbound.ident, getattr(msg, "reason", ""))

    def _order(self, command: str, reason: str) -> None:
        """The operator's ``stop`` or ``release`` for this robot."""
        if command == "stop" and not self.stopped:
            self.stopped = True
            log.warning("stopped by the operator: holding until released")
            self.emit("stopped", task=None, by="operator", reason=reason)
        elif command == "release" and (self.held or self.stopped):
            self._release("operator")
        elif command == "release":
            log.info("released by the operator, but not held")

    def _from_others(self, inbound: Inbound) -> bool:
        """Whether ``inbound`` came from another process (a token's loss comes from none)."""
        if inbound.kind == "alive":
            return bool(inbound.alive) and inbound.ident != self.robot_id
        return inbound.kind not in ROBOT_KINDS or inbound.ident != self.robot_id

    def _pause(self, paused: bool, by: str) -> None:
        if paused != self.paused:
            log.warning("%s by %s", "paused" if paused else "pause over", by)
        self.paused = paused

    def _release(self, by: str) -> None:
        self.held = False
        self.stopped = self.stopped and by != "operator"  # only the operator ends a stop
        log.warning("released by %s: %s", by, "still stopped" if self.stopped else "driving on")
        self.emit("released", task=None, by=by)  # no task: not ALLIANCE's ``released``
