"""Across machines, as near as one host gets: control and robots in separate network
namespaces joined by a veth pair, robots connecting to control by endpoint."""

import json
import os
import shutil
import subprocess
import sys
import time

import pytest
from conftest import dwell_mission

from cams.net import messages
from cams.net.bus import Keys
from cams.net.record import read_recording

pytestmark = pytest.mark.slow


def ip(*args):
    return subprocess.run(["ip", *args], capture_output=True, text=True, timeout=30)


@pytest.fixture
def namespaces():
    """Two namespaces ``control`` and ``robots`` on 10.77.<n>.1 and .2 over veth."""
    if shutil.which("ip") is None:
        pytest.skip("no 'ip' command (iproute2), cannot make network namespaces")
    tag = os.getpid() % 10000
    a, b = f"camsc{tag}", f"camsr{tag}"
    net = f"10.77.{tag % 250}"
    made = ip("netns", "add", a)
    if made.returncode != 0:
        pytest.skip(f"cannot create network namespaces here: {made.stderr.strip()}")
    try:
        ip("netns", "add", b)
        steps = [
            ("link", "add", f"vc{tag}", "type", "veth", "peer", "name", f"vr{tag}"),
            ("link", "set", f"vc{tag}", "netns", a),
            ("link", "set", f"vr{tag}", "netns", b),
            ("-n", a, "addr", "add", f"{net}.1/24", "dev", f"vc{tag}"),
            ("-n", b, "addr", "add", f"{net}.2/24", "dev", f"vr{tag}"),
            ("-n", a, "link", "set", f"vc{tag}", "up"),
            ("-n", b, "link", "set", f"vr{tag}", "up"),
            ("-n", a, "link", "set", "lo", "up"),
            ("-n", b, "link", "set", "lo", "up"),
        ]
        for step in steps:
            done = ip(*step)
            if done.returncode != 0:
                pytest.skip(
                    f"cannot wire the namespaces (ip {' '.join(step)}): {done.stderr.strip()}"
                )
        yield a, b, f"{net}.1"
    finally:
        ip("netns", "del", a)  # deleting a namespace removes its end of the veth pair
        ip("netns", "del", b)


def stop(procs, files):
    """Kill whatever still runs and close the log files."""
    for p in procs:
        if p.poll() is None:
            p.kill()
            p.wait()
    for f in files:
        f.close()


def succeeded(out, said):
    """The summary of a run in which every task was done and both robots lived."""
    s = json.loads((out / "summary.json").read_text())
    assert s["result"] == "succeeded", said
    assert all(t["done"] for t in s["tasks"])
    assert {r["id"] for r in s["robots"] if r["alive"]} == {"r1", "r2"}
    return s


def test_control_and_robots_in_separate_namespaces(tmp_path, namespaces, child_env):
    ns_control, ns_robots, address = namespaces
    mission = dwell_mission(tmp_path, work=(2.0, 1.0), mission_id="netns")
    out = tmp_path / "run"
    endpoint = f"tcp/{address}:7600"  # the namespace is ours alone: every port is free
    env = {**os.environ, **child_env}
    cams = [sys.executable, "-m", "cams.cli"]
    procs = []
    try:
        procs.append(
            subprocess.Popen(
                [
                    "ip",
                    "netns",
                    "exec",
                    ns_control,
                    *cams,
                    "control",
                    "--mission",
                    str(mission),
                    "--listen",
                    endpoint,
                    "--out",
                    str(out),
                    "--speed",
                    "max",
                ],
                env=env,
                stdout=subprocess.PIPE,
                stderr=subprocess.STDOUT,
                text=True,
            )
        )
        for r in ("r1", "r2"):
            procs.append(
                subprocess.Popen(
                    [
                        "ip",
                        "netns",
                        "exec",
                        ns_robots,
                        *cams,
                        "robot",
                        "--mission",
                        str(mission),
                        "--id",
                        r,
                        "--connect",
                        endpoint,
                    ],
                    env=env,
                    stdout=subprocess.PIPE,
                    stderr=subprocess.STDOUT,
                    text=True,
                )
            )
        control_out, _ = procs[0].communicate(timeout=180)
        assert procs[0].returncode == 0, control_out
        for p in procs[1:]:
            robot_out, _ = p.communicate(timeout=60)
            assert p.returncode == 0, robot_out
    finally:
        stop(procs, [])
    succeeded(out, control_out)


def test_link_outages_short_costs_delay_long_drops_and_readmits(tmp_path, namespaces, child_env):
    """Every robot behind one link: a 3 s outage (under zenoh's 10 s lease) costs only the
    delay; a 14 s one drops both robots, control waits (rejoin_grace), and both are
    re-admitted when the link heals; the mission still succeeds."""
    ns_control, ns_robots, address = namespaces
    link = f"vr{os.getpid() % 10000}"  # the robots' end of the veth pair (see namespaces)
    mission = dwell_mission(
        tmp_path, work=(24.0, 24.0), speed=2.0, time_limit=300.0, mission_id="outage"
    )
    out = tmp_path / "run"
    endpoint = f"tcp/{address}:7601"
    env = {**os.environ, **child_env}
    cams = [sys.executable, "-m", "cams.cli"]
    names = ("control", "r1", "r2")
    logs = {name: tmp_path / f"{name}.log" for name in names}
    commands = {
        "control": [ns_control, *cams, "control", "--listen", endpoint, "--out", str(out)]
        + ["--join-timeout", "300"],
        **{r: [ns_robots, *cams, "robot", "--id", r, "--connect", endpoint] for r in names[1:]},
    }

    def said():
        return "".join(f"--- {n}\n{logs[n].read_text()}" for n in names if logs[n].exists())

    def running():
        return logs["control"].exists() and ": activate" in logs["control"].read_text()

    procs, files, outages = [], [], []
    try:
        for name in names:
            files.append(open(logs[name], "w"))  # noqa: SIM115 (closed below)
            procs.append(
                subprocess.Popen(
                    ["ip", "netns", "exec", *commands[name], "--mission", str(mission)],
                    env=env,
                    stdout=files[-1],
                    stderr=subprocess.STDOUT,
                )
            )
        started = time.monotonic()
        while not running():  # the log is the only window into the other namespace
            assert procs[0].poll() is None and time.monotonic() - started < 300, said()
            time.sleep(0.2)
        for seconds in (3.0, 14.0):
            down = time.time()
            assert ip("-n", ns_robots, "link", "set", link, "down").returncode == 0
            time.sleep(seconds)  # the outage itself: the fault lasts this long
            assert ip("-n", ns_robots, "link", "set", link, "up").returncode == 0
            outages.append((down, time.time()))
            time.sleep(1.0)  # the link stays up a moment between the outages
        assert procs[0].wait(240) == 0, said()
        for p in procs[1:]:
            assert p.wait(90) == 0, said()
    finally:
        stop(procs, files)
    s = succeeded(out, said())
    keys = Keys("outage")
    records = [(r, *keys.kind_of(r.key)) for r in read_recording(out)]
    (short, long) = outages
    gone = [(r, ident) for r, kind, ident in records if kind == "alive" and r.alive is False]
    events = [messages.decode(k, r.payload) for r, k, _ in records if k == "event"]
    admits = [(r.received, ident) for r, kind, ident in records if kind == "admit"]
    # the short outage: nobody lost, nobody declared failed, nobody re-admitted
    assert not [r for r, _ in gone if short[0] <= r.received <= short[1] + 1.0], said()
    assert not [a for a in admits if a[0] < long[0]], said()
    # the long one: both robots left the lockstep and were taken back once the link healed
    left = {ident for r, ident in gone if long[0] <= r.received <= long[1]}
    left |= {e.robot for e in events if e.event == "robot_failed"}
    assert left >= {"r1", "r2"}, said()
    assert {ident for t, ident in admits if t >= long[1]} == {"r1", "r2"}, said()
    for task in s["tasks"]:
        assert len([e for e in events if e.event == "finished" and e.task == task["id"]]) == 1


def test_two_routers_across_namespaces_one_killed(tmp_path, namespaces, child_env):
    """Robots on their own machine with two routers: router A beside control, router B
    beside the robots, linked over the veth. Control knows both from the mission's
    ``[bus] routers`` (A first); the robots are on B first. SIGKILL A mid-mission:
    control moves to B across the link and the mission goes on in lockstep."""
    ns_control, ns_robots, address = namespaces
    near = f"tcp/{address}:7610"  # router A, in control's namespace
    far = f"tcp/{address.rsplit('.', 1)[0]}.2:7610"  # router B, in the robots'
    mission = dwell_mission(
        tmp_path,
        work=(12.0, 6.0),
        speed=2.0,
        mission_id="routers",
        extra=f'\n[bus]\nrouters = ["{near}", "{far}"]\n',
    )
    out = tmp_path / "run"
    env = {**os.environ, **child_env}
    cams = [sys.executable, "-m", "cams.cli"]
    names = ("router-a", "router-b", "control", "r1", "r2")
    logs = {name: tmp_path / f"{name}.log" for name in names}
    commands = {
        "router-a": [ns_control, *cams, "router", "--listen", near, "--connect", far],
        "router-b": [ns_robots, *cams, "router", "--listen", far, "--connect", near],
        "control": [ns_control, *cams, "control", "--mission", str(mission), "--out", str(out)]
        + ["--join-timeout", "300"],
        **{
            r: [ns_robots, *cams, "robot", "--mission", str(mission), "--id", r]
            + ["--connect", far, "--connect", near, "--join-timeout", "300"]
            for r in ("r1", "r2")
        },
    }

    def said():
        return "".join(f"--- {n}\n{logs[n].read_text()}" for n in names if logs[n].exists())

    def running():
        return logs["control"].exists() and ": activate" in logs["control"].read_text()

    procs, files = {}, []
    try:
        for name in names:
            files.append(open(logs[name], "w"))  # noqa: SIM115 (closed below)
            procs[name] = subprocess.Popen(
                ["ip", "netns", "exec", *commands[name]],
                env=env,
                stdout=files[-1],
                stderr=subprocess.STDOUT,
            )
        started = time.monotonic()
        while not running():  # the log is the only window into the other namespace
            assert procs["control"].poll() is None and time.monotonic() - started < 300, said()
            time.sleep(0.2)
        assert procs["control"].poll() is None, said()  # mid-mission
        procs["router-a"].kill()
        procs["router-a"].wait()
        killed = time.time()
        assert procs["control"].wait(240) == 0, said()
        for r in ("r1", "r2"):
            assert procs[r].wait(90) == 0, said()
        assert procs["router-b"].poll() is None, said()  # routing outlives the mission
    finally:
        stop(procs.values(), files)
    succeeded(out, said())
    text = said()
    assert "going on" not in text and "failed at" not in text, text  # lockstep intact
    assert f"joining {near}, {far} as zenoh client" in logs["control"].read_text()
    keys = Keys("routers")
    records = [(r, *keys.kind_of(r.key)) for r in read_recording(out)]
    clocks = [messages.decode("clock", r.payload).t for r, kind, _ in records if kind == "clock"]
    assert clocks == [round(0.1 * (i + 1), 9) for i in range(len(clocks))]  # no tick lost
    after = [r for r, kind, _ in records if kind == "clock" and r.received > killed]
    assert len(after) > 10, said()  # the mission went on well past the kill
