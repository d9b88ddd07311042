"""The page's commands, carried out by the very functions the ``cams`` verbs call.

A command comes from the page as JSON: ``{"verb": ..., "robot" | "task" | "priority" |
"tasks" | "reason": ...}``. The verbs are the keys of the operator's commands:
said (:data:`SAID`: pause, resume, stop, release; ``robot`` nil: every robot) through
:func:`cams.runtime.commands.say`, and answered by mission control
(:data:`cams.runtime.orders.ANSWERED`: cancel, add, forfeit, priority, finish,
decommission, recommission, close, open) through :func:`cams.runtime.commands.order`.
:func:`carry_out` checks the command's shape first, as the CLI's parser does, and
answers as the CLI's exit code does: accepted
(``ok`` true), refused (false, with the reason) or unanswered (null).
"""

from __future__ import annotations

import math
from typing import Any

from cams.config.mission import Mission
from cams.net.bus import CONTROL_ID, Bus
from cams.net.messages import MAX_TEXT
from cams.runtime.commands import order, say
from cams.runtime.orders import ACCEPTED, ANSWERED

SAID = ("pause", "resume", "stop", "release")  # nobody answers these
FOR_ROBOTS = ("stop", "release")  # said to a robot, or with ``robot`` nil to every one
SERVICE = ("decommission", "recommission")  # a robot out of service and back
MODES = ("reassign", "finish")  # how a decommissioned robot leaves its task
MAX_CORNERS = 256  # of a zone closed at run time (Control.polygon's bound)
TIMEOUT = 10.0  # wall seconds to see the addressee and to hear the answer
MAX_TASKS_TEXT = 1_000_000  # characters of an add's ``[[tasks]]`` (as cams task add's file)


class Refused(ValueError):
    """A command the console does not send: its shape is wrong (the message says how)."""


def check(command: dict[str, Any], mission: Mission) -> dict[str, Any]:
    """The command's arguments, checked; raises :class:`Refused` saying what is wrong."""
    verb = command.get("verb")
    if verb not in SAID + ANSWERED:
        raise Refused(f"verb: expected one of {', '.join(SAID + ANSWERED)}, found {verb!r}")
    args: dict[str, Any] = {"reason": _text(command, "reason", MAX_TEXT) or ""}
    if verb in FOR_ROBOTS:
        robot = command.get("robot")
        robots = [r.id for r in mission.robots]
        if robot is not None and robot not in robots:
            raise Refused(f"robot: expected one of {', '.join(robots)} or null, found {robot!r}")
        args["robot"] = robot
    if verb in SERVICE:
        robot = command.get("robot")
        robots = [r.id for r in mission.robots]
        if robot not in robots:
            raise Refused(f"robot: expected one of {', '.join(robots)}, found {robot!r}")
        args["robot"] = robot
        mode = command.get("mode")
        if verb == "decommission" and mode is not None and mode not in MODES:
            raise Refused(f"mode: expected {' or '.join(MODES)}, found {mode!r}")
        args["mode"] = mode if verb == "decommission" else None
    if verb in ("close", "open"):
        args["zone"] = _text(command, "zone", 64, required=True)
    if verb == "close":
        args["polygon"] = _polygon(command.get("polygon"))
    if verb in ("cancel", "forfeit", "priority"):
        args["task"] = _text(command, "task", 64, required=True)
    if verb == "priority":
        value = command.get("priority")
        if not isinstance(value, int) or isinstance(value, bool):
            raise Refused(f"priority: expected a whole number, found {value!r}")
        args["priority"] = value
    if verb == "add":
        args["tasks"] = _text(command, "tasks", MAX_TASKS_TEXT, required=True)
    return {"verb": verb, **args}


def _polygon(value: Any) -> list[list[float]]:
    """A zone's corners: 3 to MAX_CORNERS pairs of finite numbers (mission control checks more)."""
    ok = (
        isinstance(value, list)
        and 3 <= len(value) <= MAX_CORNERS
        and all(
            isinstance(p, list)
            and len(p) == 2
            and all(isinstance(v, int | float) and not isinstance(v, bool) for v in p)
            and all(math.isfinite(v) for v in p)
            for p in value
        )
    )
    if not ok:
        raise Refused(f"polygon: expected 3 to {MAX_CORNERS} corners [x, y], found {value!r:.80}")
    return [[float(x), float(y)] for x, y in value]


def _text(command: dict[str, Any], key: str, most: int, required: bool = False) -> str | None:
    value = command.get(key)
    if value is None and not required:
        return None
    if not isinstance(value, str) or not value or len(value) > most:
        raise Refused(f"{key}: expected a text of 1 to {most} characters, found {value!r:.80}")
    return value


def carry_out(bus: Bus, args: dict[str, Any], mission: Mission) -> dict[str, Any]:
    """Send a checked command on ``bus`` (polled by no one else); the answer for the page."""
    verb, reason = args["verb"], args["reason"]
    if verb in SAID:
        robot = args.get("robot")
        whom = [CONTROL_ID] if verb not in FOR_ROBOTS else [robot] if robot else _robots(mission)
        if say(bus, verb, whom, robot=robot, reason=reason, timeout=TIMEOUT):
            return {"ok": True, "reason": "sent"}
        return {"ok": None, "reason": f"{' or '.join(whom)} not on the bus; nothing sent"}
    reply = order(
        bus,
        verb,
        task=args.get("task"),
        tasks=args.get("tasks"),
        priority=args.get("priority"),
        robot=args.get("robot"),
        mode=args.get("mode"),
        zone=args.get("zone"),
        polygon=args.get("polygon"),
        reason=reason,
        timeout=TIMEOUT,
    )
    return {"ok": reply.accepted, "reason": ACCEPTED if reply.accepted else reply.reason}


def _robots(mission: Mission) -> list[str]:
    return [r.id for r in mission.robots]
