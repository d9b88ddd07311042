import time

import msgpack

from cams.cli import main
from cams.net import messages
from cams.net.bus import Bus, BusConfig, Keys, free_endpoint
from cams.net.messages import Progress
from cams.net.record import Recorder, read_meta, read_recording, republish

KEYS = Keys("rec")


def progress(i):
    return Progress(task="dig", t=0.1 * i, robot="r1", progress=i / 10, done=i == 10)


def make_recording(run_dir, n=10):
    rec = Recorder(run_dir, {"mission": "rec"})
    for i in range(1, n + 1):
        rec.write(1000.0 + i, KEYS.progress("dig"), messages.encode(progress(i)), None)
    rec.write(1011.0, KEYS.alive("r1"), None, False)
    rec.write(1012.0, KEYS.progress("dig"), b"\xc1garbage", None)
    rec.flush()
    return rec


def test_recording_is_lossless_and_survives_a_torn_tail(tmp_path):
    rec = make_recording(tmp_path)
    with open(tmp_path / "bus.msgpack", "ab") as f:  # a crash in the middle of a record
        f.write(msgpack.packb([1013.0, KEYS.clock(), b"x" * 50, None])[:20])
    records = list(read_recording(tmp_path))
    assert len(records) == 12
    assert [messages.decode("progress", r.payload) for r in records[:10]] == [
        progress(i) for i in range(1, 11)
    ]
    assert (records[10].payload, records[10].alive) == (None, False)
    assert records[11].payload == b"\xc1garbage"  # malformed payloads are kept too
    rec.write_meta(result="succeeded", reason="done")
    rec.close()
    assert read_meta(tmp_path)["result"] == "succeeded"
    assert read_meta(tmp_path)["schema_version"] == messages.SCHEMA_VERSION


def test_replay_prints_every_record(tmp_path, capsys):
    make_recording(tmp_path).close()
    assert main(["replay", str(tmp_path)]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == 12
    assert '"progress":0.5' in lines[4] and "liveliness gone" in lines[10]
    assert "MALFORMED" in lines[11]
    assert main(["replay", str(tmp_path / "missing")]) == 2


def test_republish_puts_the_payloads_back_on_the_bus(tmp_path):
    make_recording(tmp_path).close()
    ep = free_endpoint()
    with (
        Bus(KEYS, BusConfig(mode="router", listen=(ep,))) as hub,
        Bus(KEYS, BusConfig(mode="client", connect=(ep,))) as player,
    ):
        hub.subscribe(KEYS.progress())
        deadline = time.monotonic() + 10
        while hub.poll(0.05) is None and time.monotonic() < deadline:  # until routes exist
            player.put(KEYS.progress("dig"), progress(0))
        for _ in hub.drain():
            pass
        assert republish(tmp_path, player, speed=float("inf")) == 11
        got = []
        deadline = time.monotonic() + 10
        while (len(got) < 10 or hub.counters.dropped_malformed < 1) and (
            time.monotonic() < deadline
        ):
            if (m := hub.poll(0.1)) is not None:
                got.append(m.message)
        assert got == [progress(i) for i in range(1, 11)]  # the garbage one is dropped
        assert hub.counters.dropped_malformed == 1
