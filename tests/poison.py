# ruff: noqa: E501 - one poison message a line reads best
"""The poison messages of issue 11, for the quickstart mission: each one crashed a receiver.

Some do not decode (wrong lengths, out of range, bad ids, nesting 1000 deep); the
rest decode but make no sense for the mission (a robot or task it does not have,
cells off its 64 x 64 grid, a clock that does not advance by one tick). Every
one must be dropped and counted; none may change what the team does.
"""

from __future__ import annotations

import msgpack

from cams.net import messages
from cams.net.bus import Keys
from cams.net.messages import Activity, Clock, Event, Obstacles, Progress

ROBOTS = ("scout1", "scout2", "hauler1")
TASKS = ("survey-plot", "dig-pit", "haul-spoil")
DEEP = 1000
SCHEMA = messages.SCHEMA_VERSION  # so that only the poison makes them malformed


def _deep(inner: bytes = b"\x01") -> bytes:
    """A msgpack value nested ``DEEP`` arrays deep."""
    return b"\x91" * DEEP + inner


def _map(fields: dict, raw: dict[str, bytes] | None = None) -> bytes:
    """A msgpack map with the schema version, then ``fields``, then ``raw`` pre-packed values."""
    raw = raw or {}
    out = msgpack.packb({"schema": SCHEMA, **fields})
    n = 1 + len(fields) + len(raw)
    body = out[1:]  # a fixmap header: fewer than 16 entries here
    assert n < 16
    for key, value in raw.items():
        body += msgpack.packb(key) + value
    return bytes([0x80 | n]) + body


def state(robot: str = "ghost", **over) -> dict:
    fields = dict(
        robot=robot, tick=1, t=0.1, pose=[1.0, 1.0, 0.0], v=0.0, omega=0.0, wheels=[0.0, 0.0]
    )
    fields |= dict(distance=0.0, energy=0.0, clearance=None, task=None, replans=0, takeovers=0)
    fields |= dict(team_sent=0, sent=0, received=0, dropped=0, refused=0)
    return fields | over


def poison(mission_id: str = "quickstart") -> list[tuple[str, bytes]]:
    """(key, payload) of every poison message; a real robot's id appears only where the
    payload is refused by the codec or makes no sense, so none is a forgery of a teammate."""
    k = Keys(mission_id)
    enc = messages.encode
    row = dict.fromkeys(messages.PLAN_COLUMNS, 0.0) | {"seg": 0, "type": 0, "kind": "path"}
    bad: list[tuple[str, bytes]] = [
        # map/obstacles that crashed every robot
        (k.obstacles("scout1"), enc(Obstacles(robot="scout1", t=1.0, cells=[[1, 2, 3]]))),
        (k.obstacles("scout1"), enc(Obstacles(robot="scout1", t=1.0, cells=[[1]]))),
        (k.obstacles("scout1"), enc(Obstacles(robot="scout1", t=1.0, cells=[[2**64 - 1, 0]]))),
        (k.obstacles("scout1"), enc(Obstacles(robot="scout1", t=1.0, cells=[[-1, 0]]))),
        # decodes, but off the 64 x 64 grid / from a robot the mission does not have
        (k.obstacles("scout1"), enc(Obstacles(robot="scout1", t=1.0, cells=[[64, 3]]))),
        (k.obstacles("ghost"), enc(Obstacles(robot="ghost", t=1.0, cells=[[3, 3]]))),
        # clocks that do not advance by one tick
        (k.clock(), enc(Clock(tick=2, t=0.2, dt=0.1, sent={}))),  # once the run is past it
        (k.clock(), enc(Clock(tick=100000, t=0.1, dt=0.1, sent={}))),
        (k.clock(), enc(Clock(tick=2, t=0.2, dt=1e308, sent={}))),
        (k.clock(), enc(Clock(tick=2, t=-0.2, dt=0.1, sent={}))),
        (k.clock(), enc(Clock(tick=2, t=0.2, dt=0.1, sent={"ghost": 1}))),
        # nesting 1000 deep in Event.detail and a Plan row
        (k.event("scout1"), _map(dict(robot="scout1", t=1.0, event="x", task=None), {"detail": b"\x81\xa1d" + _deep()})),
        (k.plan("scout1"), _map(dict(robot="scout1", t=1.0, task=None, duration=1.0), {"table": b"\x91\x81\xa1x" + _deep()})),
        # shapes and ranges the README's table refuses
        (k.state("scout1"), msgpack.packb({"schema": SCHEMA, **state("scout1", pose=[1.0, 2.0, 3.0, 4.0])})),
        (k.state("scout1"), msgpack.packb({"schema": SCHEMA, **state("scout1", wheels=[1.0])})),
        (k.state("scout1"), msgpack.packb({"schema": SCHEMA, **state("scout1", tick=-1)})),
        (k.state("ghost"), msgpack.packb({"schema": SCHEMA, **state("ghost", tick=10**6)})),
        (k.progress("scout1", "dig-pit"), enc(Progress(task="dig-pit", t=1.0, robot="scout1", progress=7.5, done=True))),
        (k.progress("scout1", "dig-pit"), enc(Progress(task="dig-pit", t=-1.0, robot="scout1", progress=1.0, done=True))),
        (k.progress("scout1", "nope"), enc(Progress(task="nope", t=1.0, robot="scout1", progress=1.0, done=True))),
        (k.activity("scout1"), enc(Activity(robot="", t=1.0, task=None, behavior=None, progress=0.0, motivation={}))),
        (k.activity("scout1"), enc(Activity(robot="a/b", t=1.0, task=None, behavior=None, progress=0.0, motivation={}))),
        (k.activity("scout1"), enc(Activity(robot="*", t=1.0, task=None, behavior=None, progress=0.0, motivation={}))),
        (k.activity("ghost"), enc(Activity(robot="ghost", t=1.0, task="dig-pit", behavior="excavate", progress=0.5, motivation={"dig-pit": 99.0}))),
        (k.activity("scout1"), enc(Activity(robot="scout1", t=1.0, task="no-such-task", behavior="x", progress=0.5, motivation={}))),
        (k.event("scout1"), enc(Event(robot="scout1", t=1.0, event="e", task=None, detail={"x": float("nan")}))),
        (k.event("scout1"), msgpack.packb({"schema": SCHEMA, "robot": "scout1", "t": 1.0, "event": "e", "task": None, "detail": {"b": b"\x00"}})),
        (k.plan("scout1"), msgpack.packb({"schema": SCHEMA, "robot": "scout1", "t": 1.0, "task": None, "duration": 1.0, "table": [[1, 2]]})),
        (k.plan("scout1"), msgpack.packb({"schema": SCHEMA, "robot": "scout1", "t": 1.0, "task": None, "duration": 1.0, "table": [{**row, "extra": 1}]})),
        (k.control("pause"), enc(messages.Control(sender="a b", t=1.0, reason=""))),
    ]  # fmt: skip
    return bad


def huge(mission_id: str = "quickstart") -> tuple[str, bytes]:
    """An event whose kind is a 10⁷-character string."""
    ev = Event(robot="scout1", t=1.0, event="x" * 10**7, task=None, detail={})
    return Keys(mission_id).event("scout1"), messages.encode(ev)
