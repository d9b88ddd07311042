"""Issue 11: no input, however formed, crashes the loader, the codec or a receiver.

Each property runs a few hundred inputs here (a few seconds); the same properties
marked ``fuzz`` run 100 000 inputs each: ``pytest -m fuzz tests/test_fuzz.py``.
"""

import io
import math
import os
import random
import re
import time
from pathlib import Path

import msgpack
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from poison import ROBOTS, TASKS, state

from cams.config.mission import load_mission
from cams.config.robot_model import load_robot_model
from cams.config.schema import ValidationError
from cams.net import messages
from cams.net.bus import Bus, BusConfig, Inbound, Keys, free_endpoint
from cams.net.messages import Activity, Clock, MalformedMessage, Obstacles, Progress
from cams.runtime.live import LiveView
from cams.runtime.mission_control import MissionControl
from cams.runtime.robot_node import RobotNode

ROOT = Path(__file__).resolve().parent.parent
QUICKSTART = (ROOT / "missions" / "quickstart.toml").read_bytes()
ROBOT_FILE = (ROOT / "robots" / "atrv-mini.toml").read_bytes()
FUZZ = int(os.environ.get("CAMS_FUZZ_INPUTS", "100000"))
QUICK = settings(
    max_examples=100, deadline=None, suppress_health_check=list(HealthCheck), database=None
)
LONG = settings(
    max_examples=FUZZ, deadline=None, suppress_health_check=list(HealthCheck), database=None
)
COUNTS = Path(os.environ.get("CAMS_FUZZ_COUNTS", "/dev/null"))

# -- mutated files through the loader ----------------------------------------------------
EXTREME = [
    b"1e308",
    b"-1e308",
    b"5e-10",
    b"1e-300",
    b"1e9",
    b"0",
    b"-1",
    b"nan",
    b"inf",
    b"1" + b"0" * 400,
    b"9" * 5000,
    b"18446744073709551615",
    b"[4.0, 2.0]",
    b"[1e30, 64]",
    b"[100000, 100000]",
    b"[1, 2, 3]",
    b"[]",
    b'"x"',
    b'"a/b"',
    b"true",
    b"{}",
    b"[" * 900 + b"]" * 900,
    b'"' + b"x" * 20000 + b'"',
]
NUMBER = re.compile(rb"(?<![\w.])-?\d+(\.\d+)?(e-?\d+)?(?![\w.])|\[[^\[\]\n]*\]|\"[^\"\n]*\"")


class Drawn:
    """Choices drawn by hypothesis (so failures shrink)."""

    def __init__(self, draw):
        self.draw = draw

    def int(self, lo: int, hi: int) -> int:
        return self.draw(st.integers(lo, hi))

    def real(self, lo: float, hi: float) -> float:
        return self.draw(st.floats(lo, hi))

    def one(self, options):
        return self.draw(st.sampled_from(options))

    def bytes(self, lo: int, hi: int) -> bytes:
        return self.draw(st.binary(min_size=lo, max_size=hi))

    def text(self, hi: int) -> str:
        return self.draw(st.text(max_size=hi))


class Seeded(Drawn):
    """The same choices from a seeded generator: fast enough for 100 000 inputs."""

    def __init__(self, seed: int):
        self.rng = random.Random(seed)

    def int(self, lo: int, hi: int) -> int:
        return self.rng.randint(lo, hi)

    def real(self, lo: float, hi: float) -> float:
        return self.rng.uniform(lo, hi) if hi - lo < 1e300 else lo + self.rng.random() * hi

    def one(self, options):
        return self.rng.choice(list(options))

    def bytes(self, lo: int, hi: int) -> bytes:
        return self.rng.randbytes(self.rng.randint(lo, hi))

    def text(self, hi: int) -> str:
        return "".join(
            chr(self.rng.choice([self.rng.randint(32, 126), self.rng.randint(0, 0x2FFF)]))
            for _ in range(self.rng.randint(0, hi))
        )


def mutate(original: bytes, pick: Drawn) -> bytes:
    """The file with a few mutations: values replaced, lines deleted or duplicated, bytes."""
    data = original
    for _ in range(pick.int(1, 4)):
        how = pick.one(["value", "value", "delete", "duplicate", "bytes", "cut"])
        lines = data.split(b"\n")
        i = pick.int(0, max(len(lines) - 1, 0))
        if how == "value":
            spans = list(NUMBER.finditer(data))
            if spans:
                m = pick.one(spans)
                new = pick.one(EXTREME) if pick.int(0, 3) else pick.bytes(0, 8)
                data = data[: m.start()] + new + data[m.end() :]
        elif how == "delete":
            data = b"\n".join(lines[:i] + lines[i + 1 :])
        elif how == "duplicate":
            data = b"\n".join(lines[: i + 1] + lines[i:])
        elif how == "bytes":
            at = pick.int(0, len(data))
            data = data[:at] + pick.bytes(1, 16) + data[at:]
        else:
            data = data[: pick.int(0, len(data))]
    return data


def mutated(original: bytes):
    return st.composite(lambda draw: mutate(original, Drawn(draw)))()


@pytest.fixture(scope="module", autouse=True)
def known_plugins():
    """The installed behaviours, looked up once: scanning entry points is most of a load's
    time, and it is not what these tests are about."""
    import cams.config.mission as mission_module

    classes = mission_module.behavior_classes()
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(mission_module, "behavior_classes", lambda: classes)
        yield


def _one_line_problems(load, path: Path, data: bytes) -> None:
    """Loading either succeeds or raises ValidationError of ``FILE: key.path: ...`` lines."""
    path.write_bytes(data)
    try:
        load(path)
    except ValidationError as exc:
        assert exc.problems
        for line in exc.problems:
            assert line.startswith(f"{path}: "), line
            assert "Traceback" not in line


@pytest.fixture(scope="module")
def mission_path(tmp_path_factory):
    """Where a mutated mission is written, with the stock robots beside it."""
    folder = tmp_path_factory.mktemp("mutated")
    (folder / "robots").symlink_to(ROOT / "robots")
    return folder / "m.toml"


def _mission_case(path: Path, data: bytes) -> None:
    _one_line_problems(load_mission, path, data)


@QUICK
@given(data=mutated(QUICKSTART))
def test_mutated_missions_load_or_say_why(mission_path, data):
    _mission_case(mission_path, data)


@QUICK
@given(data=mutated(ROBOT_FILE))
def test_mutated_robot_files_load_or_say_why(tmp_path_factory, data):
    _one_line_problems(load_robot_model, tmp_path_factory.mktemp("r") / "r.toml", data)


# -- every message type through the decoder ---------------------------------------------
def any_value(pick: Drawn, depth: int = 0):
    """Any msgpack value, nested up to 3 deep."""
    how = pick.int(0, 9 if depth < 3 else 6)
    if how == 0:
        return None
    if how == 1:
        return pick.one([True, False])
    if how == 2:
        return pick.int(-(2**63), 2**64 - 1)
    if how == 3:
        return pick.one([math.nan, math.inf, -math.inf, 0.0, -1.0, 1e308, pick.real(-1e6, 1e6)])
    if how == 4:
        return pick.text(8)
    if how in (5, 6):
        return pick.bytes(0, 8) if how == 5 else pick.one(["", "a/b", "*", "x" * 65, "scout1"])
    if how in (7, 8):
        return [any_value(pick, depth + 1) for _ in range(pick.int(0, 4))]
    return {pick.text(4): any_value(pick, depth + 1) for _ in range(pick.int(0, 4))}


VALID = {
    "clock": dict(tick=1, t=0.1, dt=0.1, sent={"scout1": 0}),
    "state": state("scout1"),
    "activity": dict(
        robot="scout1",
        t=1.0,
        task=None,
        behavior=None,
        progress=0.0,
        motivation={},
        done={"dig-pit": ["scout1", 0.5]},
    ),
    "plan": dict(robot="scout1", t=1.0, task=None, duration=1.0, table=[]),
    "event": dict(robot="scout1", t=1.0, event="e", task=None, detail={}),
    "progress": dict(task="dig-pit", t=1.0, robot="scout1", progress=0.5, done=False),
    "obstacles": dict(robot="scout1", t=1.0, cells=[[1, 2]]),
    "control": dict(sender="me", t=1.0, reason=""),
    "admit": dict(robot="scout1", tick=3, t=0.3, state=None, progress={"dig-pit": 0.5}),
    "view": dict(
        t=0.3,
        robots={"scout1": dict(task="dig-pit", v=0.5, t=0.3)},
        tasks={"dig-pit": dict(progress=0.5, holder="scout1", done=False)},
    ),
}


def payload(pick: Drawn) -> tuple[str, bytes]:
    """(kind, payload): a valid message with fields replaced, dropped or added, or raw bytes."""
    kind = pick.one(sorted(messages.TYPES))
    if pick.int(0, 9) == 0:
        return kind, pick.bytes(0, 64)
    fields = {"schema": messages.SCHEMA_VERSION, **VALID[kind]}
    for _ in range(pick.int(0, 3)):
        key = pick.one([*fields, "extra"])
        if pick.int(0, 1):
            fields[key] = any_value(pick)
        else:
            fields.pop(key, None)
    return kind, msgpack.packb(fields, use_bin_type=True)


payloads = st.composite(lambda draw: payload(Drawn(draw)))


def _decode_case(kind: str, payload: bytes) -> None:
    try:
        message = messages.decode(kind, payload)
    except MalformedMessage:
        return
    # what decodes is what the README's table promises
    again = messages.decode(kind, messages.encode(message))
    assert again == message
    for name in message.__struct_fields__:
        value = getattr(message, name)
        if isinstance(value, float):
            assert math.isfinite(value)
        if name in ("robot", "sender", "task") and value is not None:  # Control's are optional
            assert re.fullmatch(r"[A-Za-z0-9_-]{1,64}", value)


@QUICK
@given(case=payloads())
def test_every_message_type_decodes_or_is_malformed(case):
    _decode_case(*case)


ID_PLACES = [  # (kind, where an id sits: a field, a map's keys, a map's values' first item)
    ("clock", "sent", "key"),
    ("state", "robot", None),
    ("state", "task", None),
    ("activity", "robot", None),
    ("activity", "task", None),
    ("activity", "motivation", "key"),
    ("activity", "done", "key"),
    ("activity", "done", "value"),
    ("plan", "robot", None),
    ("plan", "task", None),
    ("event", "robot", None),
    ("event", "task", None),
    ("progress", "task", None),
    ("progress", "robot", None),
    ("obstacles", "robot", None),
    ("control", "sender", None),
    ("admit", "robot", None),
    ("admit", "progress", "key"),
    ("admit", "state", "robot"),
    ("view", "robots", "key"),
    ("view", "robots", "task"),
    ("view", "tasks", "key"),
    ("view", "tasks", "holder"),
]


@pytest.mark.parametrize(("kind", "field", "part"), ID_PLACES)
@pytest.mark.parametrize("bad", ["a/b", "a b", "*", "dig$", "é", "x" * 65, ""])
def test_every_id_of_every_message_type_is_checked(kind, field, part, bad):
    """Ids are one zenoh key chunk wherever they sit, also inside a map or a nested state."""
    fields = {"schema": messages.SCHEMA_VERSION, **VALID[kind]}
    good = "scout1"
    value = next(iter(VALID[kind][field].values()), 0.5) if part in ("key", "value") else None
    if part is None:
        fields[field] = bad
    elif part == "key":
        fields[field] = {bad: value}
    elif part == "value":
        fields[field] = {"dig-pit": [bad, 0.5]}
    elif part == "robot":  # a field of the state inside an admission
        fields[field] = {"schema": messages.SCHEMA_VERSION, **state(good), part: bad}
    else:  # a field of the entries of a view's map
        ((key, entry),) = VALID[kind][field].items()
        fields[field] = {key: {**entry, part: bad}}
    with pytest.raises(MalformedMessage):
        messages.decode(kind, msgpack.packb(fields, use_bin_type=True))
    fields[field] = {  # and the same place with a good id decodes
        None: good,
        "key": {good: value},
        "value": {"dig-pit": [good, 0.5]},
        "robot": {"schema": messages.SCHEMA_VERSION, **state(good)},
    }.get(part, VALID[kind][field])
    messages.decode(kind, msgpack.packb(fields, use_bin_type=True))


@pytest.mark.parametrize(
    "done",
    [
        {"dig-pit": ["scout1"]},  # not a pair
        {"dig-pit": ["scout1", 0.5, 1.0]},
        {"dig-pit": ["scout/1", 0.5]},  # not an id
        {"dig pit": ["scout1", 0.5]},
        {"dig-pit": ["scout1", -1.0]},  # a time before the mission
        {"dig-pit": ["scout1", math.nan]},
        {"dig-pit": ["scout1", math.inf]},
        {"dig-pit": "scout1"},
        {f"t{i}": ["scout1", 0.5] for i in range(messages.MAX_TASKS + 1)},  # over the bound
    ],
    ids=["one", "three", "slash", "space", "negative", "nan", "inf", "flat", "too-many"],
)
def test_activity_done_outside_its_bounds_is_malformed(done):
    """``Activity.done``: at most MAX_TASKS task ids, each to [a robot id, a time >= 0]."""
    fields = {"schema": messages.SCHEMA_VERSION, **VALID["activity"], "done": done}
    with pytest.raises(MalformedMessage):
        messages.decode("activity", msgpack.packb(fields, use_bin_type=True))
    if done == {"dig-pit": ["scout1"]}:  # and at the bound, it decodes
        fields["done"] = {f"t{i}": ["scout1", 0.5] for i in range(messages.MAX_TASKS)}
        assert len(messages.decode("activity", msgpack.packb(fields)).done) == messages.MAX_TASKS


# -- decoded-but-nonsense messages into the handlers ------------------------------------
def _not_in(pick: Drawn, names) -> str:
    alphabet = "abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789_-"
    name = "".join(pick.one(alphabet) for _ in range(pick.int(1, 12)))
    return name if name not in names else name + "-x"


def nonsense_case(pick: Drawn):
    """(kind, message) that decodes but makes no sense for the quickstart mission."""
    t = pick.real(0, 1e6)
    which = pick.one(["robot", "task", "cells", "clock", "motivation", "done"])
    if which == "robot":
        return "activity", Activity(
            robot=_not_in(pick, ROBOTS), t=t, task=None, behavior=None, progress=0.5, motivation={}
        )
    if which == "task":
        task = _not_in(pick, TASKS)
        return "progress", Progress(task=task, t=t, robot="scout2", progress=1.0, done=True)
    if which == "motivation":
        motivation = {_not_in(pick, TASKS): 99.0}
        return "activity", Activity(
            robot="scout2", t=t, task=None, behavior=None, progress=0.0, motivation=motivation
        )
    if which == "done":  # a finish of a task the mission does not have
        done = {_not_in(pick, TASKS): ("scout2", t)}
        return "activity", Activity(
            robot="scout2", t=t, task=None, behavior=None, progress=0.0, motivation={}, done=done
        )
    if which == "cells":
        cells = [[pick.int(64, 2**31 - 1), pick.int(0, 2**31 - 1)] for _ in range(pick.int(1, 5))]
        if pick.int(0, 1):  # off in the column instead
            cells = [[c, r] for r, c in cells]
        return "obstacles", Obstacles(robot="scout2", t=t, cells=cells)
    tick, dt = pick.int(1, 2**40), pick.real(1e-9, 1e308)
    if tick == 1 and math.isclose(dt, 0.1) and math.isclose(t, 0.1):
        tick = 2  # the one sensible first clock
    return "clock", Clock(tick=tick, t=t, dt=dt, sent={})


nonsense = st.composite(lambda draw: nonsense_case(Drawn(draw)))


@pytest.fixture(scope="module")
def receivers(tmp_path_factory):
    """A robot node and mission control of the quickstart mission, each on a real bus."""
    mission = load_mission(ROOT / "missions" / "quickstart.toml")
    keys = Keys(mission.id)
    buses = [Bus(keys, BusConfig(mode="peer", listen=(free_endpoint(),))) for _ in range(2)]
    try:
        node = RobotNode(mission, "scout1", buses[0])
        control = MissionControl(mission, buses[1], tmp_path_factory.mktemp("control"))
        view = LiveView(mission, out=io.StringIO(), tty=False)
        yield keys, node, control, view
        control.recorder.close()
    finally:
        for bus in buses:
            bus.close()


def _key(keys: Keys, kind: str, message) -> str:
    return {
        "activity": lambda: keys.activity(message.robot),
        "progress": lambda: keys.progress(message.robot, message.task),
        "obstacles": lambda: keys.obstacles(message.robot),
        "clock": keys.clock,
    }[kind]()


def _handlers_case(receivers, case) -> None:
    keys, node, control, view = receivers
    kind, message = case
    key = _key(keys, kind, message)
    before = (
        node.known.sum(),
        dict(node.alliance.motivation),
        set(node.done),
        node.lockstep.last_tick,
    )
    ledger = [dict(e.__dict__) for e in control.ledger.tasks.values()]
    dropped = node.bus.counters.dropped_malformed
    inbound = Inbound(key, kind, None, message, time.time())
    node.sense.vouch(inbound)  # a host's check once for all its robots passes no nonsense
    assert not inbound.sound
    if isinstance(message, Clock):
        assert not node.sensible(inbound)
    else:
        node.handle(inbound)
    assert node.bus.counters.dropped_malformed == dropped + 1
    after = (
        node.known.sum(),
        dict(node.alliance.motivation),
        set(node.done),
        node.lockstep.last_tick,
    )
    assert after == before
    assert not node.inbox._pending  # nothing held for a later tick either
    counters = control.bus.counters
    dropped = counters.dropped_malformed + counters.dropped_unauthorized
    control.receive((key, messages.encode(message), time.time(), None))
    assert [dict(e.__dict__) for e in control.ledger.tasks.values()] == ledger
    if kind in ("activity", "progress"):  # control has no grid, and takes no clock
        assert counters.dropped_malformed + counters.dropped_unauthorized == dropped + 1
    # the launcher's live view shows what comes; nonsense must not end it or add rows
    view.feed(inbound)
    assert list(view.robots) == list(ROBOTS) and list(view.tasks) == list(TASKS)
    assert view.lines()


@QUICK
@given(case=nonsense())
def test_nonsense_is_dropped_by_node_and_control_and_ends_no_live_view(receivers, case):
    _handlers_case(receivers, case)


def test_a_vouched_clock_is_still_checked_against_the_receivers_own_tick(receivers):
    keys, node, _, _ = receivers
    clock = Inbound(keys.clock(), "clock", None, Clock(tick=2, t=0.2, dt=0.1, sent={}), 0.0)
    node.sense.vouch(clock)
    assert clock.sound  # its tick, time and length agree: the host passes it to every robot
    assert node.sense.nonsense(clock, after=1) is None
    assert node.sense.nonsense(clock, after=2) == "clock tick 2 after tick 2: expected tick 3"


# -- the same at 100 000 inputs each: pytest -m fuzz ------------------------------------
def _fuzz(name: str, case) -> None:
    """Run ``case(pick)`` on FUZZ seeded inputs; append the count to $CAMS_FUZZ_COUNTS."""
    started = time.monotonic()
    for seed in range(FUZZ):
        case(Seeded(seed))
    with COUNTS.open("a") as fh:
        fh.write(f"{name}: {FUZZ} inputs in {time.monotonic() - started:.0f} s\n")


@pytest.mark.fuzz
def test_fuzz_missions(mission_path):
    _fuzz("missions", lambda pick: _mission_case(mission_path, mutate(QUICKSTART, pick)))


@pytest.mark.fuzz
def test_fuzz_robot_files(tmp_path):
    path = tmp_path / "r.toml"
    _fuzz(
        "robot files",
        lambda pick: _one_line_problems(load_robot_model, path, mutate(ROBOT_FILE, pick)),
    )


@pytest.mark.fuzz
def test_fuzz_decoder():
    _fuzz("decoder", lambda pick: _decode_case(*payload(pick)))


@pytest.mark.fuzz
def test_fuzz_handlers(receivers):
    _fuzz("handlers", lambda pick: _handlers_case(receivers, nonsense_case(pick)))
