"""Across machines, as near as one host gets: control and robots in separate network
namespaces joined by a veth pair, robots connecting to control by endpoint."""

import json
import os
import shutil
import subprocess
import sys

import pytest
from conftest import dwell_mission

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
        for p in procs:
            if p.poll() is None:
                p.kill()
                p.wait()
    s = json.loads((out / "summary.json").read_text())
    assert s["result"] == "succeeded"
    assert all(t["done"] for t in s["tasks"])
    assert {r["id"] for r in s["robots"] if r["alive"]} == {"r1", "r2"}
