"""Issue 11: no input, however formed, crashes the loader, the codec or a receiver.

Each property runs a few hundred inputs here (a few seconds); the same properties
marked ``fuzz`` run 100 000 inputs each: ``pytest -m fuzz tests/test_fuzz.py``.
"""

import math
import os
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
from cams.runtime.mission_control import MissionControl
from cams.runtime.robot_node import RobotNode

ROOT = Path(__file__).resolve().parent.parent
QUICKSTART = (ROOT / "missions" / "quickstart.toml").read_bytes()
ROBOT_FILE = (ROOT / "robots" / "atrv-mini.toml").read_bytes()
FUZZ = 100_000
QUICK = settings(
    max_examples=150, deadline=None, suppress_health_check=list(HealthCheck), database=None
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


@st.composite
def mutated(draw, original: bytes) -> bytes:
    """The file with a few mutations: values replaced, lines deleted or duplicated, bytes."""
    data = original
    for _ in range(draw(st.integers(1, 4))):
        how = draw(st.sampled_from(["value", "value", "delete", "duplicate", "bytes", "cut"]))
        lines = data.split(b"\n")
        i = draw(st.integers(0, max(len(lines) - 1, 0)))
        if how == "value":
            spans = list(NUMBER.finditer(data))
            if spans:
                m = draw(st.sampled_from(spans))
                new = draw(st.sampled_from(EXTREME) | st.binary(max_size=8))
                data = data[: m.start()] + new + data[m.end() :]
        elif how == "delete":
            data = b"\n".join(lines[:i] + lines[i + 1 :])
        elif how == "duplicate":
            data = b"\n".join(lines[: i + 1] + lines[i:])
        elif how == "bytes":
            at = draw(st.integers(0, len(data)))
            data = data[:at] + draw(st.binary(min_size=1, max_size=16)) + data[at:]
        else:
            data = data[: draw(st.integers(0, len(data)))]
    return data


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


def _mission_case(tmp_path_factory, data: bytes) -> None:
    folder = tmp_path_factory.mktemp("m", numbered=True)
    (folder / "robots").symlink_to(ROOT / "robots")
    _one_line_problems(load_mission, folder / "m.toml", data)


@QUICK
@given(data=mutated(QUICKSTART))
def test_mutated_missions_load_or_say_why(tmp_path_factory, data):
    _mission_case(tmp_path_factory, data)


@QUICK
@given(data=mutated(ROBOT_FILE))
def test_mutated_robot_files_load_or_say_why(tmp_path_factory, data):
    _one_line_problems(load_robot_model, tmp_path_factory.mktemp("r") / "r.toml", data)


# -- every message type through the decoder ---------------------------------------------
LEAF = (
    st.none()
    | st.booleans()
    | st.integers(min_value=-(2**64) + 1, max_value=2**64 - 1)
    | st.floats()
    | st.text(max_size=8)
    | st.binary(max_size=8)
)
ANY = st.recursive(
    LEAF,
    lambda inner: (
        st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=4), inner, max_size=4)
    ),
    max_leaves=12,
)
VALID = {
    "clock": dict(tick=1, t=0.1, dt=0.1, sent={"scout1": 0}),
    "state": state("scout1"),
    "activity": dict(robot="scout1", t=1.0, task=None, behavior=None, progress=0.0, motivation={}),
    "plan": dict(robot="scout1", t=1.0, task=None, duration=1.0, table=[]),
    "event": dict(robot="scout1", t=1.0, event="e", task=None, detail={}),
    "progress": dict(task="dig-pit", t=1.0, robot="scout1", progress=0.5, done=False),
    "obstacles": dict(robot="scout1", t=1.0, cells=[[1, 2]]),
    "control": dict(sender="me", t=1.0, reason=""),
}


@st.composite
def payloads(draw):
    """(kind, payload): a valid message with fields replaced, dropped or added, or raw bytes."""
    kind = draw(st.sampled_from(sorted(messages.TYPES)))
    if draw(st.integers(0, 9)) == 0:
        return kind, draw(st.binary(max_size=64))
    fields = {"schema": 1, **VALID[kind]}
    for _ in range(draw(st.integers(0, 3))):
        key = draw(st.sampled_from([*fields, "extra"]))
        if draw(st.booleans()):
            fields[key] = draw(ANY)
        else:
            fields.pop(key, None)
    return kind, msgpack.packb(fields, use_bin_type=True)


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
        if name in ("robot", "sender") or (name == "task" and value is not None):
            assert re.fullmatch(r"[A-Za-z0-9_-]{1,64}", value)


@QUICK
@given(case=payloads())
def test_every_message_type_decodes_or_is_malformed(case):
    _decode_case(*case)


# -- decoded-but-nonsense messages into the handlers ------------------------------------
def _not_in(names):
    return st.from_regex(r"\A[A-Za-z0-9_-]{1,12}\Z").filter(lambda s: s not in names)


@st.composite
def nonsense(draw):
    """(key suffix kind, message) that decodes but makes no sense for the quickstart mission."""
    t = draw(st.floats(0, 1e6))
    which = draw(st.sampled_from(["robot", "task", "cells", "clock", "motivation"]))
    if which == "robot":
        robot = draw(_not_in(ROBOTS))
        return "activity", Activity(
            robot=robot, t=t, task=None, behavior=None, progress=0.5, motivation={}
        )
    if which == "task":
        task = draw(_not_in(TASKS))
        return "progress", Progress(task=task, t=t, robot="scout2", progress=1.0, done=True)
    if which == "motivation":
        task = draw(_not_in(TASKS))
        return "activity", Activity(
            robot="scout2", t=t, task=None, behavior=None, progress=0.0, motivation={task: 99.0}
        )
    if which == "cells":
        off = st.tuples(st.integers(64, 2**31 - 1), st.integers(0, 2**31 - 1))
        cells = [list(rc) for rc in draw(st.lists(off, min_size=1, max_size=5))]
        if draw(st.booleans()):  # off in the column instead
            cells = [[c, r] for r, c in cells]
        return "obstacles", Obstacles(robot="scout2", t=t, cells=cells)
    tick = draw(st.integers(1, 2**40))
    dt = draw(st.floats(1e-9, 1e308))
    clock = Clock(tick=tick, t=t, dt=dt, sent={})
    if tick == 1 and math.isclose(dt, 0.1) and math.isclose(t, 0.1):
        clock = Clock(tick=2, t=t, dt=dt, sent={})
    return "clock", clock


@pytest.fixture(scope="module")
def receivers(tmp_path_factory):
    """A robot node and mission control of the quickstart mission, each on a real bus."""
    mission = load_mission(ROOT / "missions" / "quickstart.toml")
    keys = Keys(mission.id)
    buses = [Bus(keys, BusConfig(mode="peer", listen=(free_endpoint(),))) for _ in range(2)]
    try:
        node = RobotNode(mission, "scout1", buses[0])
        control = MissionControl(mission, buses[1], tmp_path_factory.mktemp("control"))
        yield keys, node, control
        control.recorder.close()
    finally:
        for bus in buses:
            bus.close()


def _key(keys: Keys, kind: str, message) -> str:
    return {
        "activity": lambda: keys.activity(message.robot),
        "progress": lambda: keys.progress(message.task),
        "obstacles": keys.obstacles,
        "clock": keys.clock,
    }[kind]()


def _handlers_case(receivers, case) -> None:
    keys, node, control = receivers
    kind, message = case
    key = _key(keys, kind, message)
    before = (node.known.sum(), dict(node.alliance.motivation), set(node.done), node.last_tick)
    ledger = [dict(e.__dict__) for e in control.ledger.tasks.values()]
    dropped = node.bus.counters.dropped_malformed
    inbound = Inbound(key, kind, None, message, time.time())
    if isinstance(message, Clock):
        assert not node.sensible(inbound)
    else:
        node.handle(inbound)
    assert node.bus.counters.dropped_malformed == dropped + 1
    after = (node.known.sum(), dict(node.alliance.motivation), set(node.done), node.last_tick)
    assert after == before
    assert not node.inbox._pending  # nothing held for a later tick either
    dropped = control.bus.counters.dropped_malformed
    control.receive((key, messages.encode(message), time.time(), None))
    assert [dict(e.__dict__) for e in control.ledger.tasks.values()] == ledger
    if kind in ("activity", "progress"):  # control has no grid, and takes no clock
        assert control.bus.counters.dropped_malformed == dropped + 1


@QUICK
@given(case=nonsense())
def test_nonsense_is_dropped_by_robot_node_and_control(receivers, case):
    _handlers_case(receivers, case)


# -- the same at 100 000 inputs each: pytest -m fuzz ------------------------------------
def _count(name: str, started: float) -> None:
    with COUNTS.open("a") as fh:
        fh.write(f"{name}: {FUZZ} inputs in {time.monotonic() - started:.0f} s\n")


@pytest.mark.fuzz
def test_fuzz_missions(tmp_path_factory):
    started = time.monotonic()
    LONG(given(data=mutated(QUICKSTART))(lambda data: _mission_case(tmp_path_factory, data)))()
    _count("missions", started)


@pytest.mark.fuzz
def test_fuzz_decoder():
    started = time.monotonic()
    LONG(given(case=payloads())(lambda case: _decode_case(*case)))()
    _count("decoder", started)


@pytest.mark.fuzz
def test_fuzz_handlers(receivers):
    started = time.monotonic()
    LONG(given(case=nonsense())(lambda case: _handlers_case(receivers, case)))()
    _count("handlers", started)
