"""ROS 2 robots end to end: `cams run` drives `cams ros2-sim` bodies over rmw_zenoh.

One run of a small two-rover mission on the field clock at speed 1. Midway the
test freezes rover1's body (SIGSTOP: its odometry stalls) and then lets it go,
pauses the mission (`cams pause`) and resumes it, and then kills rover2's body
outright. The test listens to rover1's `cmd_vel`
itself, on rmw_zenoh's exact key, decoding every Twist with its own CDR reader.
"""

import contextlib
import math
import os
import queue
import signal
import struct
import subprocess
import time
from pathlib import Path

import pytest
import zenoh
from conftest import CAMS, ROOT, Launch, our_processes, summary
from pairwise import events
from test_ros2_wire import parse_twist, write_odometry

from cams.config.mission import load_mission
from cams.drivers.driver import DriverRobot
from cams.drivers.ros2 import Ros2Driver, Ros2Params
from cams.net.bus import BusConfig
from cams.net.ros2 import ODOMETRY, TWIST, data_key

MISSION = (ROOT / "missions" / "ros2-quickstart.toml").read_text()


def small_mission(directory: Path) -> Path:
    """ros2-quickstart as shipped, under a path of the test's own (its processes are ours)."""
    path = directory / "ros2-quickstart.toml"
    path.write_text(MISSION)
    return path


def operate(verb: str, run_dir: Path) -> None:
    """``cams pause|resume --run RUN_DIR``, as an operator types it."""
    done = subprocess.run(
        [*CAMS, verb, "--run", str(run_dir)], capture_output=True, text=True, timeout=60
    )
    assert done.returncode == 0, done.stdout + done.stderr


def sim_pid(mission: Path, robot: str) -> int:
    """The pid of robot's `cams ros2-sim` (its command line names the mission and the id)."""
    deadline = time.monotonic() + 30.0
    while time.monotonic() < deadline:
        for pid in our_processes(str(mission)):
            with contextlib.suppress(OSError):  # the title setproctitle gave it, or argv
                words = Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").split()
                if b"ros2-sim" in words and words[words.index(b"--id") + 1] == robot.encode():
                    return pid
        time.sleep(0.05)
    raise AssertionError(f"no ros2-sim process for {robot}")


class Listener:
    """A zenoh client on the run's bus hearing one rover's cmd_vel: (wall time, v, ω, stamp)."""

    def __init__(self, endpoint: str, robot: str):
        config = BusConfig(mode="client", connect=(endpoint,)).to_zenoh()
        self.session = zenoh.open(config)
        self.heard: queue.SimpleQueue = queue.SimpleQueue()
        self.log: list = []  # every sample taken from the queue
        key = data_key(0, f"/{robot}/cmd_vel", TWIST, "jazzy")
        self.sub = self.session.declare_subscriber(key, self._enqueue)

    def _enqueue(self, sample):
        att = sample.attachment
        self.heard.put((time.time(), sample.payload.to_bytes(), att and att.to_bytes()))

    def until(self, pred, timeout: float) -> list:
        """Samples heard until one satisfies ``pred`` (AssertionError if none in time)."""
        got, deadline = [], time.monotonic() + timeout
        while time.monotonic() < deadline:
            try:
                item = self.heard.get(timeout=0.2)
            except queue.Empty:
                continue
            got.append(item)
            self.log.append(item)
            if pred(item):
                return got
        raise AssertionError(f"nothing as awaited in {timeout:g} s ({len(got)} samples)")

    def close(self):
        self.sub.undeclare()
        self.session.close()


def attachment_fields(att: bytes) -> tuple[int, int, int]:
    """The test's own reading of rmw_zenoh's attachment: sequence, stamp, GID length."""
    assert len(att) == 33
    seq, stamp, size, _ = struct.unpack("<qqB16s", att)
    return seq, stamp, size


# -- the driver alone, on a real zenoh session -----------------------------------------
@pytest.fixture
def rover(sessions):
    """A ros2 driver on one session (a robot node's) and the test's robot on the other."""
    host, peer = sessions
    model = load_mission(ROOT / "missions" / "ros2-quickstart.toml").model_of("rover1")
    driver = Ros2Driver(Ros2Params(odom_timeout=0.3, lost_after=1.0))
    woken = []
    driver.setup(
        DriverRobot(
            id="rover1",
            model=model,
            start=(4.0, 4.0, math.pi / 2),
            seed=0,
            roughness=lambda x, y: 0.0,
            session=host,
            wake=lambda: woken.append(time.monotonic()),
        )
    )
    heard: queue.SimpleQueue = queue.SimpleQueue()
    key = data_key(0, "/rover1/cmd_vel", TWIST, "jazzy")
    sub = peer.declare_subscriber(
        key, lambda s: heard.put((s.payload.to_bytes(), s.attachment.to_bytes()))
    )
    odom_key = data_key(0, "/rover1/odom", ODOMETRY, "jazzy")
    pub = peer.declare_publisher(odom_key)
    seq = iter(range(1, 10**6))

    def odometry(x, y, yaw, v=0.0, omega=0.0):
        att = struct.pack("<qqB16s", next(seq), time.time_ns(), 16, b"t" * 16)
        pub.put(write_odometry(5, 0, "odom", "base_link", x, y, yaw, v, omega), attachment=att)

    try:
        yield driver, model, odometry, heard, woken
    finally:
        driver.close()
        sub.undeclare()
        pub.undeclare()


def test_the_driver_sends_what_the_tracker_commands_in_the_mission_frame(rover):
    driver, model, odometry, heard, woken = rover
    assert driver.trouble() is not None and "no odometry" in driver.trouble()
    for _ in range(100):  # a new subscriber takes a moment to be known
        odometry(1.0, 0.0, 0.0, v=0.4, omega=0.1)
        if driver.fresh():
            break
        time.sleep(0.05)
    assert woken and driver.fresh()  # the sample woke the node
    pose = driver.pose()
    assert pose.pose == pytest.approx((4.0, 5.0, math.pi / 2))  # start ⊕ odom (1, 0, 0)
    assert pose.stamp == pytest.approx(5.0) and not driver.fresh()
    assert (driver.odometry().v, driver.odometry().omega) == (0.4, 0.1)
    driver.wheels(3.0, 5.0)
    payload, att = heard.get(timeout=5.0)
    (v, _, _), (_, _, omega) = parse_twist(payload)
    g = model.geometry
    assert v == pytest.approx(g.wheel_radius * (3.0 + 5.0) / 2)  # eq. (2), by hand
    assert omega == pytest.approx(g.wheel_radius * (5.0 - 3.0) / g.track_width)
    seq, stamp, size = attachment_fields(att)
    assert (seq, size) == (1, 16) and abs(stamp - time.time_ns()) < 5e9


def test_stale_odometry_stops_the_robot_and_none_loses_it(rover):
    driver, _, odometry, heard, _ = rover
    for _ in range(100):
        odometry(0.0, 0.0, 0.0)
        if driver.fresh():
            break
        time.sleep(0.05)
    assert driver.trouble() is None
    heard_at = time.monotonic()
    while driver.trouble() is None:  # the robot's odometry stops coming
        time.sleep(0.02)
    assert time.monotonic() - heard_at >= 0.3 - 0.05
    assert "odometry older than odom_timeout (0.3 s)" in driver.trouble()
    driver.wheels(4.0, 4.0)  # the tracker asks for speed; the driver sends zero
    (v, _, _), (_, _, omega) = parse_twist(heard.get(timeout=5.0)[0])
    assert (v, omega) == (0.0, 0.0)
    while driver.lost() is None:
        time.sleep(0.05)
    assert time.monotonic() - heard_at >= 1.0 - 0.05
    assert "odometry stopped" in driver.lost()


# -- cams run on ros2-sim bodies ------------------------------------------------------
@pytest.mark.slow
@pytest.mark.timeout(240)
def test_stalled_odometry_stops_a_rover_and_a_lost_body_hands_its_task_on(tmp_path):
    mission = small_mission(tmp_path)
    out = tmp_path / "run"
    run = Launch(mission, out, "--quiet")
    listener = None
    try:
        listener = Listener(run.endpoint, "rover1")
        moving = lambda item: abs(parse_twist(item[1])[0][0]) > 0.2  # noqa: E731
        listener.until(moving, 60.0)  # rover1 under way on its survey
        tokens = [str(r.ok.key_expr) for r in listener.session.liveliness().get("@ros2_lv/**")]
        graph = {"/".join(token.split("/")[5:9]) for token in tokens}
        sim1 = sim_pid(mission, "rover1")
        os.kill(sim1, signal.SIGSTOP)  # its odometry stalls; the base cannot move either
        stalled = time.time()
        try:
            during = listener.until(lambda item: item[0] > stalled + 1.5, 10.0)
        finally:
            os.kill(sim1, signal.SIGCONT)
        resumed = time.time()
        listener.until(lambda item: item[0] > resumed and moving(item), 20.0)  # drives on
        operate("pause", out)  # the operator's pause: zero on every cmd_vel until resume
        paused = time.time()
        held = listener.until(lambda item: item[0] > paused + 1.5, 10.0)
        operate("resume", out)
        unpaused = time.time()
        listener.until(lambda item: item[0] > unpaused and moving(item), 20.0)
        os.kill(sim_pid(mission, "rover2"), signal.SIGKILL)  # rover2's body is gone for good
        assert run.wait(timeout=180) == 0, run.output
    finally:
        if listener is not None:
            listener.close()
        run.close()
    # `ros2 node list` / `ros2 topic list` on the robot: the CAMS node and the base, each
    # with its publisher and subscribers (kind/enclave/namespace/node, '/' written '%')
    for kind, node in (("NN", "cams"), ("MP", "cams"), ("MS", "cams"), ("NN", "base")):
        assert f"{kind}/%/%rover1/{node}" in graph, graph
    zero = ([0.0, 0.0, 0.0], [0.0, 0.0, 0.0])
    stale = [parse_twist(p) for t, p, _ in during if t > stalled + 0.5 + 0.15]
    assert stale and all(twist == zero for twist in stale)
    pause = [parse_twist(p) for t, p, _ in held if t > paused + 0.2]
    assert len(pause) >= 5 and all(twist == zero for twist in pause)  # said, every tick period
    seqs = [attachment_fields(a)[0] for _, _, a in listener.log]
    assert seqs == list(range(seqs[0], seqs[0] + len(seqs)))  # every cmd_vel numbered, in order
    s = summary(out)
    assert s["result"] == "succeeded", run.output
    done_by = {t["id"]: t["done_by"] for t in s["tasks"]}
    assert done_by == {"survey-east": "rover1", "survey-north": "rover1"}, done_by
    log = events(out)
    trouble = [e for e in log if e.event == "driver_trouble" and e.robot == "rover1"]
    assert len(trouble) == 1 and "odom_timeout" in trouble[0].detail["reason"], trouble
    assert [e for e in log if e.event == "driver_ok" and e.robot == "rover1"]
    lost = [e for e in log if e.event == "body_lost" and e.robot == "rover2"]
    assert lost and "odometry stopped" in lost[0].detail["reason"], lost
    assert [e for e in log if e.event == "takeover" and e.robot == "rover1"]
