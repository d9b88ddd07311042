"""Foxglove: the MCAP export read back with the `mcap` reader, the live server over WebSocket.

The oracles are independent of the writer: the recording is read with plain
msgpack, the MCAP file with the `mcap` package, the live server with a plain
`websockets` client speaking the Foxglove WebSocket protocol, and protobuf payloads are
decoded with `google.protobuf` from the schema each file or server ships.
"""

import asyncio
import base64
import json
import math
import os
import shutil
import signal
import socket
import struct
import subprocess
import sys
from collections import Counter, defaultdict

import msgpack
import pytest
import websockets
import zenoh
from conftest import ROOT, SHORT_MISSION, Launch, our_processes
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from mcap.reader import make_reader

from cams.net.bus import free_endpoint

CAMS = [sys.executable, "-m", "cams.cli"]
SCHEMA = 2  # the recorded payloads' schema version (README, bus contract)
# The Foxglove WebSocket protocol by its first name and by the one foxglove-sdk 0.30 accepts
# (it answers a client offering only foxglove.websocket.v1 with HTTP 400).
PROTOCOLS = ["foxglove.websocket.v1", "foxglove.sdk.v1"]
FOXGLOVE_SCHEMAS = {
    "/terrain": "foxglove.Grid",
    "/site": "foxglove.SceneUpdate",
    "/robots": "foxglove.SceneUpdate",
    "/tf": "foxglove.FrameTransform",
    "/events": "foxglove.Log",
}


def protobuf_class(schema_name, descriptor_set: bytes):
    """The message class of ``schema_name`` built from a serialized FileDescriptorSet."""
    files = descriptor_pb2.FileDescriptorSet.FromString(descriptor_set)
    pool = descriptor_pool.DescriptorPool()
    pending = list(files.file)
    while pending:  # add each file after the files it imports
        fd = pending.pop(0)
        try:
            pool.Add(fd)
        except TypeError:
            pending.append(fd)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(schema_name))


def recorded(run_dir):
    """Valid recorded payloads as plain maps, by kind, read with msgpack alone."""
    out = defaultdict(list)
    with open(run_dir / "bus.msgpack", "rb") as f:
        for _received, key, payload, _alive in msgpack.Unpacker(f, raw=False):
            if payload is None:
                continue
            try:
                body = msgpack.unpackb(payload, raw=False)
            except Exception:
                continue
            if not isinstance(body, dict) or body.get("schema") != SCHEMA or "t" not in body:
                continue
            if key.endswith("/state") and not {"robot", "pose"} <= body.keys():
                continue
            parts = key.split("/")  # cams/<mission>/robot/<id>/<kind>[/<task>], or cams/<m>/<kind>
            kind = parts[4] if parts[2] == "robot" else parts[2]
            out[kind].append(body)
    return out


def yaw_of(q):
    return 2 * math.atan2(q.z, q.w)


def same_angle(a, b):
    return abs(math.remainder(a - b, math.tau)) < 1e-9


def export(run_dir, path):
    return subprocess.run(
        [*CAMS, "export", str(run_dir), "--mcap", str(path)],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=300,
    )


@pytest.mark.slow
def test_exported_mcap_matches_the_recording(recorded_run, tmp_path):
    run_dir = tmp_path / "run"
    shutil.copytree(recorded_run[0], run_dir)  # a crashed-looking copy: garbage + torn tail
    with open(run_dir / "bus.msgpack", "ab") as f:
        f.write(msgpack.packb([0.0, "cams/short/robot/r1/state", b"\x93garbage", None]))
        f.write(msgpack.packb([0.0, "cams/short/robot/r1/plan", msgpack.packb({"x": 1}), None]))
        f.write(msgpack.packb([0.0, "cams/short/robot/r1/state", b"x" * 40, None])[:-7])
    rec = recorded(run_dir)
    out = tmp_path / "short.mcap"
    done = export(run_dir, out)
    assert done.returncode == 0, done.stderr
    assert "2 malformed left out" in done.stdout  # the torn tail is no record at all

    with open(out, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        topics = {c.topic: c for c in summary.channels.values()}
        for topic, name in FOXGLOVE_SCHEMAS.items():
            ch = topics[topic]
            assert summary.schemas[ch.schema_id].name == name
            assert ch.message_encoding == "protobuf"
        counts = Counter()
        tf, times = [], []
        classes = {}
        for schema, channel, message in reader.iter_messages():
            counts[channel.topic] += 1
            times.append(message.log_time)
            if channel.topic == "/tf":
                cls = classes.setdefault("tf", protobuf_class(schema.name, schema.data))
                tf.append(cls.FromString(message.data))
            elif schema.encoding == "jsonschema":
                assert channel.message_encoding == "json"
                assert json.loads(message.data)["t"] * 1e9 == pytest.approx(message.log_time)
                if channel.topic == "/tasks":
                    table = json.loads(message.data)["tasks"]

    states = rec["state"]
    assert counts["/tf"] == len(states) > 0
    for robot in ("r1", "r2"):
        assert counts[f"/motion/{robot}"] == sum(s["robot"] == robot for s in states)
        for task in ("north", "east", "corner"):
            want = sum(a["robot"] == robot and task in a["motivation"] for a in rec["activity"])
            assert counts[f"/alliance/{robot}/{task}"] == want
    for task in ("north", "east", "corner"):
        want = sum(p["task"] == task for p in rec["progress"])
        assert counts[f"/tasks/{task}"] == want
    # one table a progress message, and one more whenever a task's state changed: the
    # last says what mission control's summary says (the same ledger rules)
    assert counts["/tasks"] > len(rec["progress"]) > 0
    ended = {
        t["id"]: t["state"] for t in json.loads((run_dir / "summary.json").read_text())["tasks"]
    }
    assert {row["id"]: row["state"] for row in table} == ended
    assert counts["/events"] == len(rec["event"]) + len(rec["control"]) > 0
    assert counts["/site"] == 1 + len(rec["obstacles"])
    assert counts["/robots"] >= len(rec["plan"]) > 0
    assert counts["/terrain"] == 1

    # time range: simulated time, from the start to the newest recorded message
    exported = ("state", "activity", "plan", "event", "progress", "obstacles", "control")
    newest = max(m["t"] for kind in exported for m in rec[kind])
    assert summary.statistics.message_start_time == 0 == min(times)
    assert summary.statistics.message_end_time == max(times) == round(newest * 1e9)

    # each frame transform is the pose of the state of that robot at that time
    pose = {(s["robot"], s["t"]): s["pose"] for s in states}
    for m in tf:
        t = m.timestamp.seconds + m.timestamp.nanos * 1e-9
        match = [p for (r, ts), p in pose.items() if r == m.child_frame_id and abs(ts - t) < 1e-6]
        assert len(match) == 1 and m.parent_frame_id == "world"
        x, y, theta = match[0]
        assert (m.translation.x, m.translation.y) == (x, y)
        assert same_angle(yaw_of(m.rotation), theta)

    # bad input: the file is not overwritten, and a folder that is no run says so
    again = export(run_dir, out)
    assert again.returncode == 2 and "already exists" in again.stderr
    assert len(again.stderr.strip().splitlines()) == 1
    nothing = export(tmp_path / "nowhere", tmp_path / "x.mcap")
    assert nothing.returncode == 2 and "not a run directory" in nothing.stderr
    assert "Traceback" not in nothing.stderr and not (tmp_path / "x.mcap").exists()


async def watch(url, endpoint, seen):
    """Subscribe to /tf and /events; after the first poses, put garbage on the bus; collect."""
    async with websockets.connect(url, subprotocols=PROTOCOLS) as ws:
        assert ws.subprotocol in PROTOCOLS
        channels = {}
        subscribed = {}
        injected = False
        async for frame in ws:
            if isinstance(frame, str):
                op = json.loads(frame)
                if op["op"] == "advertise":
                    for ch in op["channels"]:
                        channels[ch["topic"]] = ch
                    seen["topics"] = set(channels)
                    wanted = [t for t in ("/tf", "/terrain") if t in channels]
                    new = [t for t in wanted if t not in subscribed.values()]
                    subs = []
                    for t in new:
                        sid = len(subscribed) + 1
                        subscribed[sid] = t
                        subs.append({"id": sid, "channelId": channels[t]["id"]})
                    if subs:
                        await ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
                continue
            assert frame[0] == 1  # message data
            sid, log_time = struct.unpack_from("<IQ", frame, 1)
            topic = subscribed[sid]
            ch = channels[topic]
            assert ch["encoding"] == "protobuf" and ch["schemaName"] == FOXGLOVE_SCHEMAS[topic]
            cls = protobuf_class(ch["schemaName"], base64.b64decode(ch["schema"]))
            seen[topic].append((log_time, cls.FromString(frame[13:]), injected))
            if topic == "/tf" and not injected and len(seen["/tf"]) >= 5:
                injected = True
                conf = zenoh.Config()
                conf.insert_json5("mode", '"client"')
                conf.insert_json5("connect/endpoints", json.dumps([endpoint]))
                conf.insert_json5("scouting/multicast/enabled", "false")
                with zenoh.open(conf) as s:  # malformed state and plan of a real robot
                    s.put("cams/short/robot/r1/state", b"\x81\xa6schema\x01")
                    s.put("cams/short/robot/r1/plan", b"\xc1not msgpack")


def poses_are_states(seen, run_dir):
    """Every pose served is one a robot reported, and the server went on after the garbage."""
    states = recorded(run_dir)["state"]
    pose = {(s["robot"], round(s["t"] * 1e9)): s["pose"] for s in states}
    assert len(seen["/tf"]) >= 10
    for log_time, m, _ in seen["/tf"]:
        stamp = m.timestamp.seconds * 1_000_000_000 + m.timestamp.nanos
        assert stamp == log_time
        x, y, theta = pose[(m.child_frame_id, stamp)]  # a pose a robot really reported
        assert (m.translation.x, m.translation.y) == (x, y)
        assert same_angle(yaw_of(m.rotation), theta)
    after = [m for _, m, injected in seen["/tf"] if injected]
    assert after, "the server went on after malformed payloads"


@pytest.mark.slow
def test_live_server_serves_the_robots_poses(tmp_path):
    mission = tmp_path / "short.toml"
    mission.write_text(SHORT_MISSION)
    port = int(free_endpoint().rsplit(":", 1)[1])
    out = tmp_path / "run"
    run = Launch(mission, out, "--speed", "10", "--kill", "r2@12", "--foxglove", str(port))
    try:
        assert f"Foxglove live view on ws://127.0.0.1:{port}" in run.output
        seen = defaultdict(list)
        asyncio.run(asyncio.wait_for(watch(f"ws://127.0.0.1:{port}", run.endpoint, seen), 300))
        code = run.wait()
    finally:
        run.close()
    assert code in (0, 1), run.output
    assert {"/tf", "/robots", "/events", "/terrain", "/site", "/motion/r1"} <= seen["topics"]
    assert seen["/terrain"], "the terrain is sent to a viewer that subscribes late"
    grid = seen["/terrain"][0][1]
    assert grid.column_count == 40 and len(grid.data) == 40 * 40 * 4

    poses_are_states(seen, out)
    assert {m.child_frame_id for _, m, _ in seen["/tf"]} == {"r1", "r2"}


@pytest.mark.slow
def test_control_foxglove_serves_from_a_process_of_its_own(tmp_path):
    mission = tmp_path / "short.toml"
    mission.write_text(SHORT_MISSION)
    endpoint = free_endpoint()
    port = int(free_endpoint().rsplit(":", 1)[1])
    out = tmp_path / "run"
    control = subprocess.Popen(
        [*CAMS, "control", "--mission", str(mission), "--listen", endpoint, "--out", str(out)]
        + ["--speed", "10", "--join-timeout", "300", "--foxglove", str(port)],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    procs = [control]
    try:
        for r in ("r1", "r2"):
            procs.append(
                subprocess.Popen(
                    [*CAMS, "robot", "--mission", str(mission), "--id", r, "--connect", endpoint],
                    stdout=subprocess.DEVNULL,
                    stderr=subprocess.DEVNULL,
                )
            )
        line = control.stdout.readline()
        while line and "Foxglove live view" not in line:
            line = control.stdout.readline()
        assert line.startswith(f"cams foxglove: Foxglove live view on ws://127.0.0.1:{port}")
        seen = defaultdict(list)
        asyncio.run(asyncio.wait_for(watch(f"ws://127.0.0.1:{port}", endpoint, seen), 300))
        control.communicate(timeout=300)
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
            p.wait()
        for pid in our_processes(str(mission)):
            os.kill(pid, signal.SIGKILL)
    assert control.returncode in (0, 1)
    assert {"/tf", "/robots", "/terrain", "/alliance/r1/north"} <= seen["topics"]
    poses_are_states(seen, out)


def test_foxglove_port_errors_are_one_line(tmp_path):
    mission = tmp_path / "short.toml"
    mission.write_text(SHORT_MISSION)
    bad = subprocess.run(
        [*CAMS, "run", str(mission), "--foxglove", "70000"], capture_output=True, text=True
    )
    assert bad.returncode == 2
    assert "--foxglove: expected PORT or HOST:PORT with PORT 0-65535, found '70000'" in bad.stderr
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        busy = subprocess.run(
            [*CAMS, "run", str(mission), "--out", str(tmp_path / "run"), "--foxglove", str(port)],
            capture_output=True,
            text=True,
        )
    assert busy.returncode == 2, busy.stdout + busy.stderr
    assert busy.stderr.startswith(f"cams run: --foxglove 127.0.0.1:{port}: ")
    assert "in use" in busy.stderr and len(busy.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "run").exists()  # nothing was started
