"""Typed bus payloads and their msgpack codec (schema version :data:`SCHEMA_VERSION`).

Every payload is a msgpack map with ``"schema"`` (the schema version) plus the fields
of one message type below; the key expression says which type (see
:meth:`cams.net.bus.Keys.kind_of`). Decoding checks the version, that every field is
present with the right type, that numbers are finite and that there are no
unknown fields, so a plain zenoh client in any language can rely on the shapes
documented in the README. Anything else raises :class:`MalformedMessage`.

The types are :class:`msgspec.Struct`: msgspec decodes and validates a map in C,
several times faster than unpacking it and checking it in Python, and the bus
decodes on every node's hot path.

Times are simulated seconds; poses are ``[x, y, theta]`` in metres and radians.
"""

from __future__ import annotations

import dataclasses
import re
import sys
from collections.abc import Callable
from typing import Annotated, Any, ClassVar

import msgspec
import numpy as np

SCHEMA_VERSION = 1
VERSION_KEY = "schema"

#: A float field: integers widen to it; nan and ±inf fail the bounds.
Finite = Annotated[float, msgspec.Meta(ge=-sys.float_info.max, le=sys.float_info.max)]


class MalformedMessage(ValueError):
    """A payload that does not decode to a valid message of its key's type."""


class Message(
    msgspec.Struct, tag_field=VERSION_KEY, tag=SCHEMA_VERSION, forbid_unknown_fields=True
):
    """Base of every payload type; ``kind`` names the key it travels on.

    The version travels as the struct tag, so every payload is a map with
    ``"schema"`` first and then exactly the fields of its type.
    """

    kind: ClassVar[str] = ""


class Clock(Message):
    """A tick: advance from ``t - dt`` to ``t``; each robot acknowledges with its :class:`State`.

    ``sent`` is, per live robot, how many team messages (activity, progress,
    obstacles) it had sent when it acknowledged the previous tick. A robot steps
    only once it has received that many from every teammate, so what it hears
    before a tick never depends on thread timing: a seeded run is repeatable.
    """

    kind: ClassVar[str] = "clock"
    tick: int
    t: Finite
    dt: Finite
    sent: dict[str, int]


class State(Message):
    """The body after tick ``tick``: pose, velocity, wheel speeds, odometry, energy, counters.

    A robot sends exactly one state per clock tick, as the last of its messages of
    that tick: it is the tick's acknowledgement (lockstep, one bus round trip).
    """

    kind: ClassVar[str] = "state"
    robot: str
    tick: int
    t: Finite
    pose: list[Finite]  # true pose [x, y, theta] from the simulated body
    v: Finite
    omega: Finite
    wheels: list[Finite]  # [left, right] wheel speeds, rad/s
    distance: Finite  # m driven so far
    energy: Finite  # J used so far
    clearance: Finite | None  # m to forbidden space on the true map now (None: there is none)
    task: str | None
    replans: int
    takeovers: int
    team_sent: int  # team messages (activity, progress, obstacles) sent so far
    sent: int  # this process's bus counters
    received: int
    dropped: int


class Activity(Message):
    """The ALLIANCE broadcast: the active task and every motivation."""

    kind: ClassVar[str] = "activity"
    robot: str
    t: Finite
    task: str | None
    behavior: str | None
    progress: Finite
    motivation: dict[str, Finite]


class Plan(Message):
    """A new trajectory: its table, one row per segment (cams.motion.trajectory)."""

    kind: ClassVar[str] = "plan"
    robot: str
    t: Finite  # simulated time the trajectory starts
    task: str | None
    duration: Finite
    table: list[dict[str, Any]]


class Event(Message):
    """A line in the log: obstacle_seen, stop_inserted, replanned, startup, takeover, fault."""

    kind: ClassVar[str] = "event"
    robot: str
    t: Finite
    event: str
    task: str | None
    detail: dict[str, Any]


class Progress(Message):
    """Task progress 0..1 and the robot holding it (a takeover resumes from here)."""

    kind: ClassVar[str] = "progress"
    task: str
    t: Finite
    robot: str
    progress: Finite
    done: bool


class Obstacles(Message):
    """Cells (row, col) of the elevation grid a robot found blocked."""

    kind: ClassVar[str] = "obstacles"
    robot: str
    t: Finite
    cells: list[list[int]]


class Control(Message):
    """A command; the key's last chunk says which (start, pause, resume, abort, end)."""

    kind: ClassVar[str] = "control"
    sender: str
    t: Finite
    reason: str


class Admit(Message):
    """Mission control takes a robot (back) into the lockstep from tick ``tick`` on.

    ``state`` is the robot's newest state control holds (None if it never sent
    one); ``progress`` is the ledger's progress of every task. A restarted robot
    resumes from them, so nothing teleports and no distance is lost.
    """

    kind: ClassVar[str] = "admit"
    robot: str
    tick: int
    t: Finite
    state: State | None
    progress: dict[str, Finite]


TYPES: dict[str, type[Message]] = {
    cls.kind: cls
    for cls in (Clock, State, Activity, Plan, Event, Progress, Obstacles, Control, Admit)
}


def encode(message: Message) -> bytes:
    """The msgpack bytes of ``message``, with the schema version."""
    return _encode(message)


def decode(kind: str, payload: bytes) -> Message:
    """Decode and validate a payload of the message type ``kind``.

    Raises:
        MalformedMessage: not msgpack, wrong version, or a field missing, extra or mistyped.
    """
    return decoder(kind)(payload)


def decoder(kind: str) -> Callable[[bytes], Message]:
    """The decoder of message type ``kind`` (what :func:`decode` calls).

    Hot receivers look it up once per key rather than once per message.

    Raises:
        MalformedMessage: there is no message type ``kind``.
    """
    found = _DECODE.get(kind)
    if found is None:
        raise MalformedMessage(f"no message type {kind!r}")
    return found


class _Version0(msgspec.Struct, tag_field=VERSION_KEY, tag=0):
    """A schema that never was, decoded alongside each type so the version is required.

    msgspec checks the tag of a lone tagged struct only when it is present; in a
    tagged union it must be there. Version 0 decodes to this and is then refused.
    """


def _decoder_of(kind: str, cls: type[Message]) -> Callable[[bytes], Message]:
    """Payload → validated ``cls``, with msgspec's errors as :class:`MalformedMessage`."""
    unpack = msgspec.msgpack.Decoder(cls | _Version0).decode

    def decode(payload: bytes) -> Message:
        try:
            message = unpack(payload)
        except msgspec.ValidationError as exc:
            raise MalformedMessage(f"{kind}: {_worded(exc)}") from None
        except msgspec.DecodeError as exc:
            raise MalformedMessage(f"not msgpack: {exc}") from None
        if message.__class__ is not cls:
            raise MalformedMessage(f"{kind}: expected schema version {SCHEMA_VERSION}, found 0")
        return message

    return decode


_BOUND = re.compile(r"`float` [<>]= -?" + re.escape(repr(sys.float_info.max)))


def _worded(exc: msgspec.ValidationError) -> str:
    """The error msgspec raised, with :data:`Finite`'s bounds said as what they mean."""
    return _BOUND.sub("a finite `float`", str(exc))


def _float_subclass(value: Any) -> float:
    """A float subclass (numpy's float64) as a float: msgspec refuses one, msgpack did not."""
    if isinstance(value, float):
        return float(value)
    raise TypeError(f"cannot encode a {type(value).__name__} in a bus message")


_encode = msgspec.msgpack.Encoder(enc_hook=_float_subclass).encode
_DECODE = {kind: _decoder_of(kind, cls) for kind, cls in TYPES.items()}


def plain(value: Any) -> Any:
    """``value`` as msgpack-able builtins (numpy scalars and arrays, tuples → lists)."""
    if isinstance(value, dict):
        return {str(k): plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [plain(v) for v in value]
    if isinstance(value, np.ndarray):
        return plain(value.tolist())
    if isinstance(value, np.generic):
        return value.item()
    if dataclasses.is_dataclass(value):
        return {f.name: plain(getattr(value, f.name)) for f in dataclasses.fields(value)}
    return value
