import queue
import time

import msgpack
import pytest

from cams.net import messages
from cams.net.bus import Bus, BusConfig, Keys, free_endpoint
from cams.net.messages import Clock, MalformedMessage, Progress

KEYS = Keys("t1")


@pytest.fixture
def pair():
    """A router and a client joined over loopback on a free port."""
    ep = free_endpoint()
    hub = Bus(KEYS, BusConfig(mode="router", listen=(ep,)))
    node = Bus(KEYS, BusConfig(mode="client", connect=(ep,)))
    try:
        yield hub, node
    finally:
        node.close()
        hub.close()


def wait_for(bus, kind, timeout=10.0):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        got = bus.poll(deadline - time.monotonic())
        if got is not None and got.kind == kind:
            return got
    raise AssertionError(f"no {kind} within {timeout} s")


def test_keys_round_trip():
    assert KEYS.kind_of(KEYS.state("r1")) == ("state", "r1")
    assert KEYS.kind_of(KEYS.progress("r1", "dig")) == ("progress", "r1")
    assert KEYS.kind_of(KEYS.clock()) == ("clock", None)
    assert KEYS.kind_of(KEYS.control("abort")) == ("control", "abort")
    assert KEYS.kind_of(KEYS.control("contact")) == ("control", "contact")
    assert KEYS.kind_of(KEYS.alive("control")) == ("alive", "control")
    for bad in ("cams/other/clock", "cams/t1/robot/r1/bogus", "cams/t1"):
        with pytest.raises(ValueError, match="not a CAMS key"):
            KEYS.kind_of(bad)


def test_config_rejects_bad_mode_and_endpoint():
    with pytest.raises(ValueError, match="mode"):
        BusConfig(mode="server")
    with pytest.raises(ValueError, match="proto/address"):
        BusConfig(connect=("127.0.0.1:7000",))
    conf = BusConfig(mode="client", connect=("tcp/127.0.0.1:9",)).to_zenoh()
    assert "false" in conf.get_json("scouting/multicast/enabled")


def test_publish_subscribe_and_malformed_drop(pair, caplog):
    hub, node = pair
    hub.subscribe(KEYS.all())
    node.subscribe(KEYS.clock())
    hub.watch_liveliness(KEYS.alive())
    node.token(KEYS.alive("r1"))
    alive = wait_for(hub, "alive")
    assert (alive.ident, alive.alive) == ("r1", True)
    # the client may miss the first put until routes settle: retry until heard
    deadline = time.monotonic() + 10
    got = None
    while got is None and time.monotonic() < deadline:
        hub.put(KEYS.clock(), Clock(tick=1, t=0.1, dt=0.1, sent={"r1": 2}))
        got = node.poll(0.2)
    assert got is not None and got.message == Clock(tick=1, t=0.1, dt=0.1, sent={"r1": 2})
    for _ in node.drain():
        pass
    p1 = Progress(task="dig", t=0.1, robot="r1", progress=0.5, done=False)
    node.put(KEYS.progress("r1", "dig"), p1)
    assert wait_for(hub, "progress").message == p1
    for garbage in (b"\xc1", msgpack.packb([1, 2]), msgpack.packb({"schema": 1, "robot": 3})):
        node.put_raw(KEYS.progress("r1", "dig"), garbage)
    node.put(
        KEYS.progress("r1", "dig"), Progress(task="dig", t=0.2, robot="r1", progress=1.0, done=True)
    )
    with caplog.at_level("WARNING", logger="cams.bus"):
        assert wait_for(hub, "progress").message.done
    assert hub.counters.dropped_malformed == 3
    assert sum("malformed" in r.message for r in caplog.records) == 1  # logged once per sender
    node.close()
    gone = wait_for(hub, "alive")
    assert (gone.ident, gone.alive) == ("r1", False)


def test_codec_round_trip_and_validation():
    p = Progress(task="dig", t=3.5, robot="r1", progress=0.25, done=False)
    assert messages.decode("progress", messages.encode(p)) == p
    raw = msgpack.unpackb(messages.encode(p))
    assert raw["schema"] == messages.SCHEMA_VERSION
    bad = [
        {**raw, "schema": 99},
        {**raw, "progress": "half"},
        {**raw, "progress": float("nan")},
        {**raw, "done": 1},
        {**raw, "extra": 1},
        {k: v for k, v in raw.items() if k != "robot"},
    ]
    for data in bad:
        with pytest.raises(MalformedMessage):
            messages.decode("progress", msgpack.packb(data))
    with pytest.raises(MalformedMessage, match="not msgpack"):
        messages.decode("progress", b"\xc1\xc1")
    with pytest.raises(MalformedMessage, match="no message type"):
        messages.decode("nope", messages.encode(p))
    # ints widen to float; the result is still the typed message
    assert messages.decode("progress", msgpack.packb({**raw, "t": 3})).t == 3.0


def test_poll_times_out_empty(pair):
    hub, _ = pair
    assert hub.poll(0.05) is None
    with pytest.raises(queue.Empty):
        hub.raw(0)


def test_the_bus_page_documents_every_key_and_payload_field():
    from pathlib import Path

    from msgspec.structs import fields

    text = (Path(__file__).resolve().parent.parent / "docs" / "bus.md").read_text()
    lines = text.splitlines()
    for cls in messages.TYPES.values():
        row = next((line for line in lines if line.startswith(f"| {cls.__name__} |")), None)
        assert row is not None, f"docs/bus.md has no payload row for {cls.__name__}"
        for f in fields(cls):
            assert f"`{f.name}`" in row, f"docs/bus.md row {cls.__name__} lacks field {f.name}"
    k = Keys("M")
    for key in (
        k.state("<id>"),
        k.activity("<id>"),
        k.plan("<id>"),
        k.event("<id>"),
        k.progress("<id>", "<task-id>"),
        k.obstacles("<id>"),
        k.clock(),
        k.view(),
        k.control("<cmd>"),
        k.control("contact"),
        k.alive("<id>"),
    ):
        assert f"| `{key.removeprefix('cams/M/')}` |" in text


def test_codec_requires_the_version_and_writes_the_documented_map():
    import numpy as np
    from msgspec.structs import asdict

    p = Progress(task="dig", t=3.5, robot="r1", progress=0.25, done=False)
    documented = {"schema": messages.SCHEMA_VERSION, **asdict(p)}
    assert messages.encode(p) == msgpack.packb(documented, use_bin_type=True)
    fields_only = {k: v for k, v in documented.items() if k != "schema"}
    for data, why in [
        (fields_only, "missing required field `schema`"),
        (
            {**documented, "schema": 0},
            f"expected schema version {messages.SCHEMA_VERSION}, found 0",
        ),
        ({**documented, "schema": True}, "schema"),
        ({**documented, "t": float("inf")}, "finite"),
        ({**documented, "t": -1.0}, ">= 0"),
        ({**documented, 7: 1}, "progress"),
    ]:
        with pytest.raises(MalformedMessage, match=why):
            messages.decode("progress", msgpack.packb(data))
    # numpy's float64 is a float, as msgpack had it; other numpy scalars are refused
    assert (
        messages.decode(
            "progress",
            messages.encode(
                Progress(task="dig", t=np.float64(3.5), robot="r1", progress=0.25, done=False)
            ),
        )
        == p
    )
    with pytest.raises(TypeError, match="int64"):
        messages.encode(Progress(task="dig", t=np.int64(3), robot="r1", progress=0.0, done=False))
