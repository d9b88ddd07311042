"""Who may say what on the bus: the checks every CAMS process makes, secure or not.

The wire (:mod:`cams.net.access`) decides who may publish under which key; these
checks tie a payload to its key, in every mode, as a second line of defence:
the id in a ``robot/<id>/...`` key must be a robot of the mission and equal the
payload's ``robot``; a progress key's task must equal the payload's ``task``;
``control/start``, ``control/end``, ``control/contact`` (two bodies touched: both
stop), ``control/beat`` (the field clock's heartbeat, which says whether the team is
paused), ``control/reply`` (its answer to an operator's command) and ``control/tasks``
(tasks it accepted to add) count only from mission control, and ``control/fault``
(which can end a robot of a shared host), ``control/release`` (a robot held for a lost
link or stopped drives on), ``control/stop`` (all-stop) and the operator's commands on
tasks and the mission (:data:`OPERATOR_ONLY`) only from the operator. What fails is
dropped and counted (``messages.dropped_unauthorized``).
"""

from __future__ import annotations

from collections.abc import Iterable

from cams.net.credentials import CONTROL_ID, OPERATOR_ID
from cams.net.messages import Control, Message

#: Commands only mission control gives (the clock has no sender: the wire decides).
CONTROL_ONLY = ("start", "end", "contact", "beat", "reply", "tasks")
#: What only the operator tells (cams run --fault, cams release, cams stop, cams task
#: cancel|add|forfeit|priority, cams mission end, cams fleet decommission|recommission,
#: cams zone close|open|limit).
OPERATOR_ONLY = ("fault", "release", "stop", "cancel", "add", "forfeit", "priority", "finish") + (
    "decommission",
    "recommission",
    "close",
    "open",
    "limit",
)


class SenderCheck:
    """The robots of one mission, and the rule tying a payload to its key."""

    def __init__(self, robots: Iterable[str]):
        self.robots = frozenset(robots)

    def refusal(self, key: str, kind: str, ident: str | None, message: Message) -> str | None:
        """Why ``message`` on ``key`` must not count, or None when it may."""
        if isinstance(message, Control):
            if ident in CONTROL_ONLY and message.sender != CONTROL_ID:
                return f"control/{ident} from {message.sender!r}, not from mission control"
            if ident in OPERATOR_ONLY and message.sender != OPERATOR_ID:
                return f"control/{ident} from {message.sender!r}, not from the operator"
            return None
        robot = getattr(message, "robot", None)
        if robot is None or ident is None:
            return None
        if ident not in self.robots:
            return f"sender {ident!r} is not a robot of the mission"
        if robot != ident:
            return f"payload robot {robot!r} on the key of {ident!r}"
        if kind == "progress" and key.rsplit("/", 1)[-1] != message.task:  # type: ignore[attr-defined]
            return f"payload task {message.task!r} on the key of another task"  # type: ignore[attr-defined]
        return None
