"""Fault injection: the one grammar of ``cams run --fault ROBOT@SECONDS:KIND[:ARG]``.

A fault names a robot, the simulated time at which it strikes and its kind;
some kinds take an argument (a duration in simulated seconds, a factor). A
DURATION fault ends when the launcher sees the clock reach SECONDS + DURATION. Every
kind is listed in :data:`KINDS` with what its argument means, so the parser, the
``--help`` text and the launcher that carries faults out share one table.
``--kill ROBOT@SECONDS`` is shorthand for ``ROBOT@SECONDS:kill``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

from cams.net.credentials import CONTROL_ID
from cams.net.messages import Control


@dataclass(frozen=True)
class FaultKind:
    """One kind of fault: its name, its argument (None if it takes none) and what it does."""

    name: str
    arg: str | None
    doc: str
    arg_range: tuple[float, float] = (0.0, math.inf)  # open at the bottom, closed at the top


KINDS: dict[str, FaultKind] = {
    k.name: k
    for k in (
        FaultKind("kill", None, "SIGKILL the robot's process"),
        FaultKind("hang", "DURATION", "SIGSTOP the robot's process, SIGCONT after DURATION"),
        FaultKind("freeze", "DURATION", "its main loop blocks for DURATION, zenoh stays up"),
        FaultKind("mute", "DURATION", "it publishes nothing for DURATION, still stepping"),
        FaultKind("partition", "DURATION", "its zenoh session closes for DURATION, then reopens"),
        FaultKind("stall", None, "wheels stop; the node stays alive and keeps broadcasting"),
        FaultKind("slow", "FACTOR", "wheel speeds scaled by FACTOR", (0.0, 1.0)),
        FaultKind(
            "battery", "CHARGE", "its state of charge drops to CHARGE (a cell fails)", (0.0, 1.0)
        ),
    )
}
#: Kinds the robot node carries out itself on ``control/fault``: their wheel-speed factor.
WHEEL_KINDS = {"stall": lambda arg: 0.0, "slow": lambda arg: arg}
#: Every kind the robot node carries out itself: the wheel kinds and its battery's charge.
NODE_KINDS = (*WHEEL_KINDS, "battery")


@dataclass(frozen=True)
class Fault:
    """A fault to inject: ``kind`` strikes ``robot`` when simulated time reaches ``at``."""

    robot: str
    at: float
    kind: str = "kill"
    arg: float | None = None

    def __str__(self) -> str:
        arg = "" if self.arg is None else f":{self.arg:g}"
        return f"{self.robot}@{self.at:g}:{self.kind}{arg}"


def grammar() -> str:
    """The accepted forms, one per kind, for messages and ``--help``."""
    return ", ".join(
        f"ROBOT@SECONDS:{k.name}" + (f":{k.arg}" if k.arg else "") for k in KINDS.values()
    )


def parse_fault(text: str) -> Fault:
    """Parse ``ROBOT@SECONDS:KIND[:ARG]``; ValueError saying what was expected and found."""
    robot, sep, rest = text.rpartition("@")
    at_text, _, tail = rest.partition(":")
    kind_name, _, arg_text = tail.partition(":")
    at = _number(at_text)
    if not sep or not robot or not (math.isfinite(at) and at >= 0.0) or not kind_name:
        raise ValueError(f"--fault expects ROBOT@SECONDS:KIND[:ARG] ({grammar()}); found {text!r}")
    kind = KINDS.get(kind_name)
    if kind is None:
        raise ValueError(f"--fault {text!r}: unknown kind {kind_name!r}; known: {', '.join(KINDS)}")
    if kind.arg is None:
        if arg_text:
            raise ValueError(f"--fault {text!r}: {kind.name} takes no argument")
        return Fault(robot, at, kind.name)
    arg = _number(arg_text)
    low, high = kind.arg_range
    if not low < arg <= high:  # NaN fails too; inf is in where the top is (a freeze for good)
        raise ValueError(
            f"--fault {text!r}: {kind.name} needs {kind.arg} in ({low:g}, {high:g}], "
            f"found {arg_text or 'nothing'!r}"
        )
    return Fault(robot, at, kind.name, arg)


def parse_kill(text: str) -> Fault:
    """Parse the shorthand ``ROBOT@SECONDS`` of ``--kill``."""
    robot, sep, at_text = text.rpartition("@")
    at = _number(at_text)
    if not sep or not robot or not (math.isfinite(at) and at >= 0.0):
        raise ValueError(f"--kill expects ROBOT@SECONDS (e.g. scout1@40), found {text!r}")
    return Fault(robot, at)


def _number(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        return math.nan


def wheel_scale(reason: str, robot_id: str, current: float) -> float:
    """The wheel-speed factor a ``control/fault`` message (``reason`` = the fault) leaves.

    ``current`` unless the fault is a wheel kind aimed at ``robot_id``.
    """
    try:
        fault = parse_fault(reason)
    except ValueError:
        return current
    if fault.robot != robot_id or fault.kind not in WHEEL_KINDS:
        return current
    return float(WHEEL_KINDS[fault.kind](fault.arg))


class Wheels(Protocol):
    """What :func:`wheels_told` reads of a robot node."""

    @property
    def id(self) -> str: ...  # noqa: D102

    wheel_scale: float
    collided: bool


def wheels_told(command: str, message: Control, node: Wheels) -> tuple[float, bool]:
    """The node's (wheel-speed factor, collided) after ``control/fault`` or ``control/contact``.

    A contact (``reason`` = the two robot ids, from mission control only) naming the
    node stops its wheels for good: no later fault gives a collided robot its wheels back.
    """
    if node.collided:
        return 0.0, True
    if command == "contact":
        hit = message.sender == CONTROL_ID and node.id in message.reason.split()
        return (0.0, True) if hit else (node.wheel_scale, False)
    return wheel_scale(message.reason, node.id, node.wheel_scale), False
