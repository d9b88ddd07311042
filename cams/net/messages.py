"""Typed bus payloads and their msgpack codec (schema version :data:`SCHEMA_VERSION`).

Every payload is a msgpack map with ``"schema"`` (the schema version) plus the fields of one
message type below; the key expression says which (:meth:`cams.net.keys.Keys.kind_of`).
Decoding checks the version, that every field is present with the right type, that numbers
are finite and that there are no unknown fields, so a plain zenoh client in any language can
rely on the shapes documented in the README. Anything else raises :class:`MalformedMessage`.

Every field is bounded (the README's payload table lists the bounds): ids match
:data:`ID_PATTERN`, strings, lists and maps have a maximum length, fixed-size
lists (poses, wheels, cells) have exactly their size, and free-form values
(``Event.detail``) nest at most :data:`MAX_DEPTH` containers deep, so no payload,
however formed, makes the decoder recurse or allocate without limit.

The types are :class:`msgspec.Struct`: msgspec decodes and validates a map in C,
several times faster than unpacking it and checking it in Python, and the bus
decodes on every node's hot path.

Times are simulated seconds; poses are ``[x, y, theta]`` in metres and radians.
"""

from __future__ import annotations

import dataclasses
import operator
import re
import sys
import types
import typing
from collections.abc import Callable, Iterable
from functools import partial
from itertools import chain
from typing import Annotated, Any, ClassVar

import msgspec
import numpy as np

SCHEMA_VERSION = 2  # 2: progress and obstacles under robot/<id>/; State.refused
VERSION_KEY = "schema"

#: A float field: integers widen to it; nan and ±inf fail the bounds.
Finite = Annotated[float, msgspec.Meta(ge=-sys.float_info.max, le=sys.float_info.max)]
#: A simulated time or an amount that cannot be negative (distance, energy, clearance).
NonNegative = Annotated[float, msgspec.Meta(ge=0.0, le=sys.float_info.max)]
Fraction = Annotated[float, msgspec.Meta(ge=0.0, le=1.0)]
#: Robot, task and sender ids: one zenoh key chunk (no ``/``, ``*``, ``$``, spaces).
ID_PATTERN = r"^[A-Za-z0-9_-]{1,64}\Z"
#: msgspec checks an id's length; its characters are checked after decoding
#: (:func:`_all_ids`), against ids seen before: msgspec's ``pattern`` runs a regex per
#: id, 40 or more of them in every activity, and was most of a robot's decoding time.
Id = Annotated[str, msgspec.Meta(min_length=1, max_length=64)]
MAX_TEXT = 1024  # characters of any other string (event kinds, reasons, detail values)
Text = Annotated[str, msgspec.Meta(max_length=MAX_TEXT)]
TasksText = Annotated[str, msgspec.Meta(min_length=1, max_length=1_000_000)]  # [[tasks]]
Priority = Annotated[int, msgspec.Meta(ge=-1000, le=1000)]  # higher first (cams.team.priority)
MAX_COUNT = 2**63 - 1
Count = Annotated[int, msgspec.Meta(ge=0, le=MAX_COUNT)]
MAX_ROBOTS = 1024  # entries of Clock.sent and Activity.motivation
MAX_TASKS = 100_000  # entries of Admit.progress: one per task, as many as a mission file may list
MAX_CELLS = 65536  # cells in one Obstacles message
MAX_CELL = 2**31 - 1  # a grid index; the receiver checks it against its grid
MAX_ROWS = 100_000  # rows of a Plan table
MAX_ITEMS = 256  # entries of Event.detail and of each list or map inside it
MAX_DEPTH = 3  # containers nested in Event.detail: detail map, then two more
#: The columns of a Plan table row (the trajectory table of cams.motion.segments).
PLAN_COLUMNS = ("seg", "type", "kind", "p0", "p1", "p2", "p3", "x", "y", "theta", "v", "omega", "t")


def _at_most(n: int) -> msgspec.Meta:
    return msgspec.Meta(max_length=n)


def _exactly(n: int) -> msgspec.Meta:
    return msgspec.Meta(min_length=n, max_length=n)


_Leaf = None | bool | int | Finite | Text
_Inner = (
    _Leaf
    | Annotated[list[_Leaf], _at_most(MAX_ITEMS)]
    | Annotated[dict[Text, _Leaf], _at_most(MAX_ITEMS)]
)
#: ``Event.detail``: a map of scalars, lists and maps at most :data:`MAX_DEPTH` deep.
Detail = Annotated[
    dict[
        Text,
        _Leaf
        | Annotated[list[_Inner], _at_most(MAX_ITEMS)]
        | Annotated[dict[Text, _Inner], _at_most(MAX_ITEMS)],
    ],
    _at_most(MAX_ITEMS),
]
Pose = Annotated[list[Finite], _exactly(3)]
XY = Annotated[list[Finite], _exactly(2)]
MAX_AHEAD = 16  # points of Activity.ahead
MAX_ROUTE = 64  # points of Activity.route
Wheels = Annotated[list[Finite], _exactly(2)]
Cell = Annotated[list[Annotated[int, msgspec.Meta(ge=0, le=MAX_CELL)]], _exactly(2)]
Cells = Annotated[list[Cell], _at_most(MAX_CELLS)]
PlanRow = Annotated[dict[Text, int | Finite | Text], _at_most(len(PLAN_COLUMNS))]
Table = Annotated[list[PlanRow], _at_most(MAX_ROWS)]
Sent = Annotated[dict[Id, Count], _at_most(MAX_ROBOTS)]
Motivation = Annotated[dict[Id, Finite], _at_most(MAX_ROBOTS)]
#: ``Activity.done``: task → [the robot that finished it, the simulated time it did].
Finishes = Annotated[dict[Id, tuple[Id, NonNegative]], _at_most(MAX_TASKS)]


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
    tick: Annotated[int, msgspec.Meta(ge=1, le=MAX_COUNT)]
    t: NonNegative
    dt: Annotated[float, msgspec.Meta(gt=0.0, le=sys.float_info.max)]
    sent: Sent


class State(Message):
    """The body after tick ``tick``: pose, velocity, wheel speeds, odometry, energy, counters.

    A robot sends exactly one state per clock tick, as the last of its messages of
    that tick: it is the tick's acknowledgement (lockstep, one bus round trip).
    """

    kind: ClassVar[str] = "state"
    robot: Id
    tick: Count
    t: NonNegative
    pose: Pose  # true pose [x, y, theta] from the simulated body
    v: Finite
    omega: Finite
    wheels: Wheels  # [left, right] wheel speeds, rad/s
    distance: NonNegative  # m driven so far
    energy: Finite  # J used so far (regeneration may make it fall)
    clearance: NonNegative | None  # m to forbidden space on the true map (None: there is none)
    task: Id | None
    replans: Count
    takeovers: Count
    team_sent: Count  # team messages (activity, progress, obstacles) sent so far
    sent: Count  # this process's bus counters
    received: Count
    dropped: Count
    refused: Count  # messages dropped because their sender may not say them
    charge: Fraction | None = None  # state of charge (None: it has no battery)
    charges: Count = 0  # charges begun
    charging_time: NonNegative = 0.0  # s on a charger
    depleted: bool = False  # flat: the robot stopped dead


class Activity(Message):
    """The ALLIANCE broadcast: active task, motivations, the sender's pose, tasks known done.

    The pose (at ``t``, the decision's instant) is what teammates estimate the
    sender's claims from, so they need not follow its every state; with
    ``ahead`` it is also where they expect its body (:mod:`cams.motion.traffic`),
    and ``route`` is the way it waits to take while ``waiting_for`` stands in it.
    ``done`` lets a mission control that was away catch up (the field clock); the
    ledger credits only the sender's own finishes (:class:`cams.runtime.ledger.Holders`).
    """

    kind: ClassVar[str] = "activity"
    robot: Id
    t: NonNegative
    task: Id | None
    behavior: Text | None
    progress: Fraction
    motivation: Motivation
    pose: Pose | None = None
    done: Finishes = msgspec.field(default_factory=dict)
    #: where its reference is every ``ahead_dt`` s after ``t`` (empty: it stays at ``pose``)
    ahead: Annotated[list[XY], _at_most(MAX_AHEAD)] = msgspec.field(default_factory=list)
    ahead_dt: NonNegative = 0.0
    waiting_for: Id | None = None  # the teammate standing in its way, if it waits for one
    route: Annotated[list[XY], _at_most(MAX_ROUTE)] = msgspec.field(default_factory=list)
    immobile: bool = False  # it cannot move (stalled, in contact, its body stopped): go round
    charger: Id | None = None  # the charger it claims: heads for, waits at or charges at
    slot: Count | None = None  # its slot there, once it holds one
    charge: Fraction | None = None  # its state of charge at t (None: it has no battery)
    n: Count = 0  # the sender's team messages with this one (cams.runtime.inbox); 0: none


class Plan(Message):
    """A new trajectory: its table, one row per segment (cams.motion.trajectory)."""

    kind: ClassVar[str] = "plan"
    robot: Id
    t: NonNegative  # simulated time the trajectory starts
    task: Id | None
    duration: NonNegative
    table: Table

    def __post_init__(self) -> None:
        """Every row has exactly the columns of the trajectory table (msgspec calls it)."""
        for i, row in enumerate(self.table):
            if len(row) != len(PLAN_COLUMNS) or not all(c in row for c in PLAN_COLUMNS):
                raise ValueError(f"table[{i}]: expected the columns {', '.join(PLAN_COLUMNS)}")
            if not isinstance(row["kind"], str) or any(
                isinstance(row[c], str) for c in PLAN_COLUMNS if c != "kind"
            ):
                raise ValueError(f"table[{i}]: expected 'kind' a string and numbers elsewhere")


class Event(Message):
    """A line in the log: obstacle_seen, stop_inserted, replanned, startup, takeover, fault."""

    kind: ClassVar[str] = "event"
    robot: Id
    t: NonNegative
    event: Text
    task: Id | None
    detail: Detail


class Progress(Message):
    """Task progress 0..1 and the robot holding it (a takeover resumes from here)."""

    kind: ClassVar[str] = "progress"
    task: Id
    t: NonNegative
    robot: Id
    progress: Fraction
    done: bool
    n: Count = 0  # the sender's team messages with this one (cams.runtime.inbox); 0: none


class Obstacles(Message):
    """Cells (row, col) of the elevation grid a robot found blocked."""

    kind: ClassVar[str] = "obstacles"
    robot: Id
    t: NonNegative
    cells: Cells
    n: Count = 0  # the sender's team messages with this one (cams.runtime.inbox); 0: none


class Control(Message):
    """A command; the key's last chunk says which (start, pause, resume, abort, end, beat, ...)."""

    kind: ClassVar[str] = "control"
    sender: Id
    t: NonNegative
    reason: Text
    robot: Id | None = None  # the robot a command is for (release, stop); None: every robot
    task: Id | None = None  # the task a command is for (cancel, forfeit, priority)
    tasks: TasksText | None = None  # tasks to add (cams task add; control/tasks: accepted)
    priority: Priority | None = None  # a task's new priority (cams task priority)
    ref: Id | None = None  # the operator's name for a command; its reply names it again
    mode: Id | None = None  # decommission: reassign (its task taken over) or finish (it)
    zone: Id | None = None  # the zone a command is for (cams zone close|limit|open)
    polygon: Annotated[list[XY], _at_most(MAX_ITEMS)] | None = None  # a zone's corners (x, y)
    speed: Finite | None = None  # a zone's speed limit, m/s (cams zone limit)


class Admit(Message):
    """Mission control takes a robot (back) into the lockstep from tick ``tick`` on.

    ``state`` is the robot's newest state control holds (None if it never sent
    one); ``progress`` is the ledger's progress of every task. A restarted robot
    resumes from them, so nothing teleports and no distance is lost.
    """

    kind: ClassVar[str] = "admit"
    robot: Id
    tick: Count
    t: NonNegative
    state: State | None
    progress: Annotated[dict[Id, Fraction], _at_most(MAX_TASKS)]
    told: Annotated[list[Control], _at_most(MAX_TASKS)] = []  # control/tasks so far, in order


class RobotView(msgspec.Struct, forbid_unknown_fields=True):
    """One robot in a :class:`View`: from its newest state."""

    task: Id | None
    v: Finite
    t: NonNegative
    charge: Fraction | None = None  # state of charge (None: no battery)
    pose: Pose | None = None  # its newest state's true pose (None: a control that sent none)
    stopped: bool = False  # held by the operator's all-stop (its events say), until released


class TaskView(msgspec.Struct, forbid_unknown_fields=True):
    """One task in a :class:`View`: from the ledger."""

    progress: Fraction
    holder: Id | None
    done: bool
    state: Text = ""  # queued, ready, underway, completed, canceled or failed (the ledger's)
    priority: Priority = 0


class View(Message):
    """What mission control knows, for watchers (the launcher's live view), a few a second.

    Control already holds every robot's newest state and the ledger, so a watcher
    takes one message per draw instead of every robot's state at every tick.
    """

    kind: ClassVar[str] = "view"
    t: NonNegative  # control's simulated time
    robots: Annotated[dict[Id, RobotView], _at_most(MAX_ROBOTS)]  # those that sent a state
    tasks: Annotated[dict[Id, TaskView], _at_most(MAX_TASKS)]


TYPES: dict[str, type[Message]] = {
    cls.kind: cls
    for cls in (Clock, State, Activity, Plan, Event, Progress, Obstacles, Control, Admit, View)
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


_ID = re.compile(ID_PATTERN)
_VALID_IDS: set[str] = set()  # ids that matched ID_PATTERN (a team's few hundred)
_MAX_VALID_IDS = 65536

#: How a value holds ids: ("one", value → its id) or ("many", value → its ids).
IdWalk = tuple[str, Callable[[Any], Any]]


def _ids_of(tp: Any) -> IdWalk | None:
    """How to find the ids inside a value of type ``tp`` (None: it holds none).

    Built once per message type; the walks are plain C calls where they can be
    (a dict's keys, ``map``, ``itemgetter``), since they run on every decode.
    """
    if tp == Id:
        return "one", _same
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if origin is Annotated:
        return _ids_of(args[0])
    if isinstance(tp, type) and issubclass(tp, msgspec.Struct):
        every = _all_ids(tp)
        return None if every is None else ("many", every)
    parts = [_ids_of(a) for a in args]
    if all(f is None for f in parts):
        return None
    if origin in (typing.Union, types.UnionType):  # X | None
        ((how, walk),) = [f for f in parts if f is not None]
        if how == "one":
            return "many", lambda v: () if v is None else (walk(v),)
        return "many", lambda v: () if v is None else walk(v)
    if origin is tuple and sum(f is not None for f in parts) == 1:
        ((k, (how, walk)),) = [(k, f) for k, f in enumerate(parts) if f is not None]
        get = operator.itemgetter(k)
        return how, get if walk is _same else lambda v: walk(get(v))
    if origin is dict and parts[0] is not None and parts[1] is None:
        return "many", _same  # the keys are ids
    if origin is dict and parts[0] is not None and parts[1] is not None:
        how, value = parts[1]
        if how == "one":
            return "many", lambda v: [*v, *map(value, v.values())]
        return "many", lambda v: [*v, *(i for x in v.values() for i in value(x))]
    if origin is list and parts[0] is not None:  # of ids, or of structs (Admit.told)
        how, item = parts[0]
        return "many", partial(map, item) if how == "one" else lambda v: chain(*map(item, v))
    raise TypeError(f"no id walk for {tp!r}")  # a new shape: add its walk here


def _same(value: Any) -> Any:
    return value


def _all_ids(cls: type[msgspec.Struct]) -> Callable[[Any], list[str]] | None:
    """Every id of a ``cls`` message or part of one (None: the type holds none)."""
    hints = typing.get_type_hints(cls, include_extras=True)
    walks = [(f, *w) for f in cls.__struct_fields__ if (w := _ids_of(hints[f])) is not None]
    if not walks:
        return None
    return lambda m: [i for f, how, walk in walks for i in _listed(how, walk(getattr(m, f)))]


def _listed(how: str, ids: Any) -> Iterable[str]:
    return (ids,) if how == "one" else ids


def _bad_id(ids: Iterable[str]) -> str | None:
    """The first id that does not match :data:`ID_PATTERN`; the good ones are remembered."""
    for i in ids:
        if i in _VALID_IDS:
            continue
        if not _ID.match(i):
            return i
        if len(_VALID_IDS) < _MAX_VALID_IDS:
            _VALID_IDS.add(i)
    return None


def _decoder_of(kind: str, cls: type[Message]) -> Callable[[bytes], Message]:
    """Payload → validated ``cls``, with msgspec's errors as :class:`MalformedMessage`."""
    unpack = msgspec.msgpack.Decoder(cls | _Version0).decode
    ids_of = _all_ids(cls)

    def decode(payload: bytes) -> Message:
        try:
            message = unpack(payload)
        except msgspec.ValidationError as exc:
            raise MalformedMessage(f"{kind}: {_worded(exc)}") from None
        except msgspec.DecodeError as exc:
            raise MalformedMessage(f"not msgpack: {exc}") from None
        if message.__class__ is not cls:
            raise MalformedMessage(f"{kind}: expected schema version {SCHEMA_VERSION}, found 0")
        if ids_of is not None and not _VALID_IDS.issuperset(ids := ids_of(message)):
            if (bad := _bad_id(ids)) is not None:
                raise MalformedMessage(
                    f"{kind}: {bad!r} is not an id (1 to 64 letters, digits, '_' or '-')"
                )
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
