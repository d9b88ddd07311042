"""End to end: real processes on a real zenoh bus (loopback, free ports, no multicast)."""

import json
import random
import re
import signal
import sys
import time
from pathlib import Path

import msgpack
import pytest
from conftest import dwell_mission, our_processes, summary

from cams.net import messages
from cams.net.bus import Bus, BusConfig, Keys
from cams.net.record import read_recording

pytestmark = pytest.mark.slow
ROOT = Path(__file__).resolve().parent.parent
CAMS = [sys.executable, "-m", "cams.cli"]


def _talk(out, until):
    """Every recorded message with a payload, per (key, sender), as (path, value) leaves.

    Leaves out what is timing by design, the ``received`` counter (arrivals so
    far) and an event's measured wall time (``seconds`` of a replan), and the
    last second before ``until``: messages of the final ticks may still be on
    their way when control ends and stops recording.
    """
    streams = {}
    for r in read_recording(out):
        if r.payload is None:
            continue  # liveliness: processes start and stop as they come
        m = msgpack.unpackb(r.payload)
        if m.get("t", 0.0) > until - 1.0:
            continue
        m.pop("received", None)
        if isinstance(m.get("detail"), dict):
            m["detail"].pop("seconds", None)
        streams.setdefault((r.key, m.get("robot")), []).append(list(_leaves(m)))
    return streams


def _leaves(value, path=""):
    if isinstance(value, dict):
        for k in sorted(value):
            yield from _leaves(value[k], f"{path}.{k}")
    elif isinstance(value, list):
        for i, v in enumerate(value):
            yield from _leaves(v, f"{path}[{i}]")
    else:
        yield path, value


def _same_talk(a, b):
    """Assert two runs' recordings agree: same messages in order per key and sender,
    strings and integers exact, floats to 1e-9 relative."""
    assert sorted(a, key=str) == sorted(b, key=str)
    for stream, ma in a.items():
        mb = b[stream]
        for i, (x, y) in enumerate(zip(ma, mb, strict=False)):
            same = [p for p, _ in x] == [p for p, _ in y] and all(
                u == pytest.approx(v, rel=1e-9, abs=1e-12) if type(u) is float else u == v
                for (_, u), (_, v) in zip(x, y, strict=True)
            )
            assert same, f"{stream} message {i} differs:\n{dict(x)}\n{dict(y)}"
        assert len(ma) == len(mb), f"{stream}: {len(ma)} vs {len(mb)} messages"


def test_quickstart_twice_same_seed_same_result(tmp_path, launch, quickstart_run):
    """Quickstart end to end (control + 3 robots); the same seed gives the same run.

    Tolerances: assignment (who held and finished each task, in order) and the
    simulated end time are exact; distances, energies, poses and clearances agree
    to 1e-9 relative (same arithmetic in the same order), and so does every
    message on the bus, in order per key and sender. Run on a loaded machine the
    robots' messages overtake clock ticks and each other, which must change
    nothing; the run must also stay in lockstep (no tick went on without an
    acknowledgement, no robot went on without a promised message).
    """
    mission = ROOT / "missions" / "quickstart.toml"
    runs, talk = [], []
    first, _ = quickstart_run
    for out in (first, tmp_path / "run1"):
        if out != first:
            run = launch(mission, out, "--speed", "max")
            code = run.wait()
            assert code == 0, run.output
        assert our_processes(str(mission)) == []  # clean shutdown: nothing left behind
        assert {p.name for p in (out / "logs").iterdir()} == {
            "control.log",
            "scout1.log",
            "scout2.log",
            "hauler1.log",
        }
        for log in (out / "logs").iterdir():
            assert "going on" not in log.read_text(), f"{log.name} left the lockstep"
        assert " lost at " not in (out / "logs" / "control.log").read_text()  # they left at the end
        runs.append(summary(out))
        talk.append(_talk(out, runs[-1]["sim_time"]))
    a, b = runs
    assert a["result"] == "succeeded" and all(t["done"] for t in a["tasks"])
    assert a["messages"]["dropped_malformed"] == 0
    assert a["sim_time"] == b["sim_time"]
    for ta, tb in zip(a["tasks"], b["tasks"], strict=True):
        assert (ta["done_by"], ta["holders"], ta["finished"]) == (
            tb["done_by"],
            tb["holders"],
            tb["finished"],
        )
    for ra, rb in zip(a["robots"], b["robots"], strict=True):
        for key in ("distance", "energy", "min_clearance"):
            assert ra[key] == pytest.approx(rb[key], rel=1e-9)
        assert ra["final_pose"] == pytest.approx(rb["final_pose"], rel=1e-9)
        assert ra["distance"] > 0
    _same_talk(*talk)
    assert "who" not in a  # summary keys are exactly the documented ones
    assert "succeeded" in run.output and "scout1" in run.output


def test_garbage_on_every_key_is_dropped_and_counted(tmp_path, launch, child_env):
    mission = dwell_mission(tmp_path, work=(4.0, 2.0), speed=20.0, mission_id="garbage")
    out = tmp_path / "run"
    run = launch(mission, out, env=child_env)
    keys = Keys("garbage")
    targets = [keys.state(r) for r in ("r1", "r2")] + [keys.activity(r) for r in ("r1", "r2")]
    targets += [
        keys.plan("r1"),
        keys.event("r2"),
        keys.progress("r1", "job0"),
        keys.progress("r2", "job1"),
        keys.obstacles("r1"),
        keys.clock(),
        keys.control("abort"),
        keys.control("end"),
        keys.control("pause"),
    ]
    rng = random.Random(1)
    garbage = [
        b"",
        b"\xc1",
        msgpack.packb([1, 2, 3]),
        msgpack.packb({"schema": 99}),
        msgpack.packb({"schema": 1, "robot": 5}),
        bytes(rng.randrange(256) for _ in range(64)),
        messages.encode(messages.Clock(tick=1, t=0.1, dt=0.1, sent={"r1": 2}))[:-1],
    ]
    sent = 0
    with Bus(keys, BusConfig(mode="client", connect=(run.endpoint,))) as bus:
        while run.proc.poll() is None and sent < 20000:
            for key in targets:
                bus.put_raw(key, garbage[sent % len(garbage)])
                sent += 1
            time.sleep(0.005)  # spread the garbage over the mission's wall time
    assert run.wait() == 0, run.output
    s = summary(out)
    assert s["result"] == "succeeded"
    assert s["messages"]["dropped_malformed"] > 0
    recorded = [r for r in read_recording(out) if r.payload in garbage]
    assert recorded, "the recording keeps malformed payloads too"


def test_sigkill_mid_task_teammate_resumes(tmp_path, launch, child_env):
    # r2 is less impatient, so r1 takes the task first and r2 waits while r1 works
    mission = dwell_mission(
        tmp_path,
        work=(6.0,),
        speed=20.0,
        mission_id="takeover",
        robot_extra={"r2": "[robots.alliance.dwell]\ndelta_fast = 1.0\n"},
    )
    out = tmp_path / "run"
    run = launch(mission, out, "--kill", "r1@3", env=child_env)
    assert run.wait() == 0, run.output
    assert "SIGKILL to r1" in run.output
    s = summary(out)
    (task,) = s["tasks"]
    assert s["result"] == "succeeded"
    assert task["holders"] == ["r1", "r2"] and task["done_by"] == "r2"
    robots = {r["id"]: r for r in s["robots"]}
    assert not robots["r1"]["alive"] and robots["r2"]["alive"]
    assert robots["r2"]["takeovers"] >= 1
    keys = Keys("takeover")
    progress = [
        messages.decode("progress", r.payload)
        for r in read_recording(out)
        if r.key in (keys.progress("r1", "job0"), keys.progress("r2", "job0")) and r.payload
    ]
    last_r1 = max(p.progress for p in progress if p.robot == "r1")
    first_r2 = next(p for p in progress if p.robot == "r2")
    assert last_r1 > 0.3  # r1 got well into the work before it died
    starts = [
        messages.decode("event", r.payload)
        for r in read_recording(out)
        if r.key == keys.event("r2") and r.payload
    ]
    resumed = next(e for e in starts if e.event == "dwell_start")
    assert resumed.detail["progress"] == pytest.approx(last_r1, abs=1e-9)  # resumed, not restarted
    assert first_r2.progress >= last_r1
    # resuming leaves (1 - last_r1) of 6 s of work: done well before a restart could be
    assert task["finished"] < resumed.t + 6.0 * (1 - last_r1) + 0.5


def test_ctrl_c_shuts_down_cleanly(tmp_path, launch, child_env):
    mission = dwell_mission(
        tmp_path, work=(1000.0,), time_limit=5000.0, speed=1.0, mission_id="ctrlc"
    )
    out = tmp_path / "run"
    run = launch(mission, out, env=child_env)
    _await_first_tick(run, out, Keys("ctrlc"))
    run.proc.send_signal(signal.SIGINT)
    assert run.wait() == 130, run.output
    assert our_processes(str(mission)) == []
    s = summary(out)
    assert s["result"] == "failed" and not s["tasks"][0]["done"]
    assert json.loads((out / "meta.json").read_text())["reason"].startswith("interrupted")


@pytest.mark.parametrize("layout", [(), ("--routers", "2")], ids=["control-routes", "routers"])
def test_a_launcher_killed_outright_leaves_nothing_running(tmp_path, launch, child_env, layout):
    """SIGKILL gives the launcher no say: the kernel signals its processes (their parent,
    the fork server, ends with the launcher); mission control takes SIGINT, ends the
    mission and writes its summary; the robots take SIGTERM."""
    mission = dwell_mission(
        tmp_path, work=(1000.0,), time_limit=5000.0, speed=1.0, mission_id="orphaned"
    )
    out = tmp_path / "run"
    run = launch(mission, out, *layout, env=child_env)
    _await_first_tick(run, out, Keys("orphaned"))
    # the mission file names control and the robots; the routers, their endpoints
    markers = [str(mission), *re.findall(r"tcp/127\.0\.0\.1:\d+", run.endpoint)]
    assert all(our_processes(m) for m in markers)  # control, the robots, the routers run
    run.proc.kill()
    run.proc.wait(60)
    deadline = time.monotonic() + 120
    while left := [pid for m in markers for pid in our_processes(m)]:
        assert time.monotonic() < deadline, f"processes outlived their launcher: {left}"
        time.sleep(0.05)  # polling /proc: no event tells us a stranger's process ended
    s = summary(out)
    assert s["result"] == "failed" and not s["tasks"][0]["done"]
    assert json.loads((out / "meta.json").read_text())["reason"].startswith("interrupted")
    assert [r["id"] for r in s["robots"]] == ["r1", "r2"]


def _await_first_tick(run, out, keys):
    """Until the recording holds a clock tick; fails if the launcher ends first."""
    deadline = time.monotonic() + 120
    while not any(r.key == keys.clock() for r in _records(out)):
        assert time.monotonic() < deadline and run.proc.poll() is None, "mission never started"
        time.sleep(0.05)  # polling a file another process writes


def _records(out):
    try:
        return list(read_recording(out))
    except FileNotFoundError:
        return []


def test_timeout_exits_nonzero_with_the_reason(tmp_path, launch, child_env):
    mission = dwell_mission(tmp_path, work=(50.0,), time_limit=3.0, speed=1000.0, mission_id="late")
    out = tmp_path / "run"
    run = launch(mission, out, "--speed", "max", env=child_env)
    assert run.wait() == 1
    assert "timeout" in run.output and "reason: time limit 3 s reached" in run.output
    assert summary(out)["result"] == "timeout"
    assert summary(out)["sim_time"] == pytest.approx(3.0)
