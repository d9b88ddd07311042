"""The operator's commands to mission control, and its answer to a cancel on ``control/reply``.

``control/pause``, ``control/resume`` and ``control/abort`` act as they come. A
``control/cancel`` goes to the ledger (:meth:`cams.runtime.ledger.TaskLedger.cancel`),
and mission control answers it on ``control/reply`` (its own key: the ACL and the
sender check let no one else say it): a Control whose ``task`` is the task's id and
whose ``reason`` is :data:`ACCEPTED`, or the refusal (an unknown task, or one ended
already) in the usual ``key.path: expected, found`` form. A refused cancel changes
nothing and is counted (``dropped_unauthorized``). Commands replayed from a recording
(:mod:`cams.runtime.resume`) are not answered again.
"""

from __future__ import annotations

from cams.net.bus import CONTROL_ID, Bus, Inbound, Keys
from cams.net.messages import Control
from cams.runtime.ledger import TaskLedger

ACCEPTED = "accepted"  # a reply's reason when the command was taken


class Orders:
    """The operator's part of :class:`cams.runtime.mission_control.MissionControl`."""

    bus: Bus
    keys: Keys
    ledger: TaskLedger
    paused: bool
    aborted: str | None
    going: bool
    t: float

    def _obey(self, inbound: Inbound) -> None:
        """Act on one of the operator's commands (any sender's but control's own)."""
        msg = inbound.message
        if inbound.ident == "pause":
            self.paused = True
        elif inbound.ident == "resume":
            self.paused = False
        elif inbound.ident == "abort":
            self.aborted = msg.reason or f"aborted by {msg.sender}"
        elif inbound.ident == "cancel":
            why = self.ledger.cancel(msg.task, msg.reason)
            if why:
                self.bus.refuse(inbound.key, why)  # already ended, or no task of the mission
            if self.going:  # live, not replayed from a recording
                answer = Control(sender=CONTROL_ID, t=self.t, reason=why or ACCEPTED, task=msg.task)
                self.bus.put(self.keys.control("reply"), answer)
