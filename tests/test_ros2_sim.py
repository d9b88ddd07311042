"""`cams ros2-sim` as a ROS 2 robot on the wire: one real process over real zenoh.

The test is a ROS 2 peer of its own: it writes the rmw_zenoh keys and the
attachment by hand, encodes and parses CDR with tests/test_ros2_wire.py's reader
and writer (not cams.net.ros2), and checks the motion against closed forms.
Every test but the last shares one `cams ros2-sim` (started with odometry
latency and noise); the last stops it with SIGTERM.
"""

import math
import queue
import re
import signal
import struct
import subprocess
import time

import pytest
import zenoh
from conftest import CAMS, ROOT
from test_ros2_wire import (
    BATTERY_HASH,
    ODOM_HASH,
    TWIST_HASH,
    parse_battery,
    parse_odometry,
    write_twist,
    yaw_of,
)

from cams.net.bus import BusConfig, free_endpoint

pytestmark = pytest.mark.slow

MISSION = """
[mission]
id = "ros2sim"
seed = 5

[terrain]
generator = "flat"
size = [40, 40]
resolution = 0.5

[[robots]]
id = "scout"
model = "atrv-mini"
start = [6.0, 8.0, 0.5]
behaviors = ["path_planner"]

[[tasks]]
id = "go"
behavior = "path_planner"
goal = [15.0, 15.0, 0.0]
"""
CMD_VEL = f"0/scout/cmd_vel/geometry_msgs::msg::dds_::Twist_/{TWIST_HASH}"
ODOM = f"0/scout/odom/nav_msgs::msg::dds_::Odometry_/{ODOM_HASH}"
BATTERY = f"0/scout/battery_state/sensor_msgs::msg::dds_::BatteryState_/{BATTERY_HASH}"
LATENCY, NOISE, WH = 0.1, 0.002, 0.5  # the sim's --odom-latency, --odom-noise, --battery-wh
GID = bytes(range(100, 116))


def wait_for_line(proc, log, text, timeout=120):
    """Wait until the process's log has a line with ``text`` (the log is the only window)."""
    start = time.monotonic()
    while text not in log.read_text():
        assert proc.poll() is None, log.read_text()
        assert time.monotonic() - start < timeout, log.read_text()
        time.sleep(0.1)
    return log.read_text()


class Sim:
    """The `cams ros2-sim` process and the test's client session to it."""

    def __init__(self, directory):
        (directory / "mission.toml").write_text(MISSION)
        self.log = directory / "sim.log"
        self.out = open(self.log, "w")  # noqa: SIM115 (closed in close)
        self.endpoint = free_endpoint()
        self.proc = subprocess.Popen(
            [*CAMS, "ros2-sim", "--mission", str(directory / "mission.toml"), "--id", "scout"]
            + ["--listen", self.endpoint, "--odom-latency", str(LATENCY)]
            + ["--odom-noise", str(NOISE), "--battery-wh", str(WH)],
            stdout=self.out,
            stderr=subprocess.STDOUT,
            cwd=ROOT,
        )
        self.session = None
        self.seq = 0
        self.odom, self.battery = queue.SimpleQueue(), queue.SimpleQueue()

    def start(self):
        """Wait for the sim to serve, join it, and take its first odometry."""
        wait_for_line(
            self.proc, self.log, f"cams ros2-sim scout: serving /scout on {self.endpoint}"
        )
        self.session = zenoh.open(BusConfig(mode="client", connect=(self.endpoint,)).to_zenoh())
        topics = ((ODOM, parse_odometry, self.odom), (BATTERY, parse_battery, self.battery))
        for key, parse, into in topics:

            def hear(sample, parse=parse, into=into):
                att = sample.attachment
                into.put((time.time_ns(), parse(sample.payload.to_bytes()), att and att.to_bytes()))

            self.session.declare_subscriber(key, hear)
        self.first_odom = self.odom.get(timeout=30)

    def twist(self, v, omega, attached=True):
        """Send one Twist on the exact rmw_zenoh key, with the attachment (or without)."""
        if not attached:
            self.session.put(CMD_VEL, write_twist(v, omega))
            return
        self.seq += 1
        stamp = struct.pack("<qqB16s", self.seq, time.time_ns(), 16, GID)
        self.session.put(CMD_VEL, write_twist(v, omega), attachment=stamp)

    def drive(self, v, omega, seconds, attached=True):
        """Command (v, omega) at 20 Hz for ``seconds``; every odometry sample heard meanwhile."""
        self.drain()
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.twist(v, omega, attached)
            time.sleep(0.05)
        return self.drain()

    def drain(self):
        got = []
        while True:
            try:
                got.append(self.odom.get_nowait())
            except queue.Empty:
                return got

    def until_still(self, timeout=15.0):
        """The first odometry sample at rest (the base halts on its own once cmd_vel is stale)."""
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            sample = self.odom.get(timeout=timeout)
            if still(sample[1]):
                return sample
        raise AssertionError("the base never came to rest")

    def close(self):
        if self.session is not None:
            self.session.close()
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()
        self.out.close()


def still(odom):
    return odom["linear"] == [0.0, 0.0, 0.0] and odom["angular"] == [0.0, 0.0, 0.0]


def stamp_s(odom):
    return odom["sec"] + odom["nanosec"] * 1e-9


@pytest.fixture(scope="module")
def sim(tmp_path_factory):
    made = Sim(tmp_path_factory.mktemp("ros2-sim"))
    try:
        made.start()
        yield made
    finally:
        made.close()


def moving(samples, v, skip=0.3):
    """The samples taken at speed: stamped ``skip`` s after the first moving one."""
    fast = [s[1] for s in samples if abs(s[1]["linear"][0]) > 0.5 * abs(v)]
    assert fast, "the base never moved"
    return [o for o in fast if stamp_s(o) >= stamp_s(fast[0]) + skip]


def test_odometry_starts_at_the_origin_of_its_own_frame(sim):
    _, odom, att = sim.first_odom
    assert (odom["frame_id"], odom["child_frame_id"]) == ("odom", "base_link")
    assert math.hypot(*odom["position"][:2]) < 6 * NOISE  # the start pose, give or take noise
    assert yaw_of(odom["orientation"]) == 0.0 and still(odom)
    assert len(att) == 33 and att[16] == 16


def test_straight_line_advances_v_t_along_its_heading(sim):
    sim.until_still()
    samples = sim.drive(0.4, 0.0, 2.0)
    fast = moving(samples, 0.4)
    a, b = fast[0], fast[-1]
    dt = stamp_s(b) - stamp_s(a)
    dx, dy = (b["position"][i] - a["position"][i] for i in (0, 1))
    assert dt > 0.8
    assert math.hypot(dx, dy) == pytest.approx(0.4 * dt, rel=0.1, abs=0.02)
    heading = yaw_of(a["orientation"])
    assert abs(math.remainder(math.atan2(dy, dx) - heading, math.tau)) < 0.1
    assert abs(yaw_of(b["orientation"]) - heading) < 0.05
    assert all(o["linear"][0] == pytest.approx(0.4, rel=0.1) for o in fast)
    seqs = [struct.unpack_from("<q", s[2])[0] for s in samples]
    assert seqs == sorted(set(seqs))  # the sim's own attachment, counting up
    lags = [(received - stamp_s(o) * 1e9) / 1e9 for received, o, _ in samples]
    assert min(lags) >= LATENCY - 0.01  # published --odom-latency after it was measured


def test_arc_turns_omega_t_on_radius_v_over_omega(sim):
    v, omega = 0.3, 0.5
    fast = moving(sim.drive(v, omega, 2.5), v)
    a, b = fast[0], fast[-1]
    dt = stamp_s(b) - stamp_s(a)
    turned = math.remainder(yaw_of(b["orientation"]) - yaw_of(a["orientation"]), math.tau)
    assert turned == pytest.approx(omega * dt, rel=0.1)
    chord = math.dist(a["position"][:2], b["position"][:2])
    assert chord == pytest.approx(2 * (v / omega) * math.sin(turned / 2), rel=0.1, abs=0.02)
    assert all(o["angular"][2] == pytest.approx(omega, rel=0.15) for o in fast)


def test_a_twist_without_attachment_is_dropped_and_counted(sim):
    """rmw_zenoh subscribers drop a sample without the attachment: so does the sim."""
    sim.until_still()
    samples = sim.drive(0.5, 0.5, 1.5, attached=False)
    assert samples and all(still(s[1]) for s in samples)
    spread = max(math.dist(s[1]["position"], samples[0][1]["position"]) for s in samples)
    assert spread < 10 * NOISE  # only odometry noise: the body stood still
    text = wait_for_line(sim.proc, sim.log, "dropped a cmd_vel without the rmw_zenoh attachment")
    assert text.count("dropped a cmd_vel without") == 1  # logged once, counted after


def test_stale_cmd_vel_halts_the_base(sim):
    sim.drive(0.4, 0.2, 1.0)
    last = time.time_ns() / 1e9
    halted = sim.until_still()[1]
    assert 0.4 <= stamp_s(halted) - last <= 3.0  # --cmd-timeout 0.5 after the last command


def test_battery_state_drains_as_it_drives(sim):
    first = sim.battery.get(timeout=10)[1]
    while not sim.battery.empty():  # the newest reading
        first = sim.battery.get()[1]
    sim.drive(0.5, 0.0, 1.5)
    while (later := sim.battery.get(timeout=10)[1])["sec"] <= first["sec"] + 1:
        pass
    assert 0.0 < later["percentage"] < first["percentage"] <= 1.0
    capacity = WH / 24.0  # Ah at the nominal 24 V
    assert later["voltage"] == 24.0 and later["present"] == 1
    assert later["capacity"] == pytest.approx(capacity, rel=1e-6)
    assert later["charge"] == pytest.approx(capacity * later["percentage"], rel=1e-5)


def test_liveliness_tokens_put_it_in_the_ros_graph(sim):
    tokens = {str(r.ok.key_expr) for r in sim.session.liveliness().get("@ros2_lv/**") if r.ok}
    zid = r"[0-9a-f]+/(\d+)"
    qos = re.escape("::,10:,:,:,,")
    expected = {
        "node": rf"@ros2_lv/0/{zid}/\1/NN/%/%scout/base",
        "cmd_vel": rf"@ros2_lv/0/{zid}/\d+/MS/%/%scout/base/%scout%cmd_vel/"
        rf"geometry_msgs::msg::dds_::Twist_/{TWIST_HASH}/{qos}",
        "odom": rf"@ros2_lv/0/{zid}/\d+/MP/%/%scout/base/%scout%odom/"
        rf"nav_msgs::msg::dds_::Odometry_/{ODOM_HASH}/{qos}",
        "battery": rf"@ros2_lv/0/{zid}/\d+/MP/%/%scout/base/%scout%battery_state/"
        rf"sensor_msgs::msg::dds_::BatteryState_/{BATTERY_HASH}/{qos}",
    }
    for what, pattern in expected.items():
        assert [t for t in tokens if re.fullmatch(pattern, t)], f"{what}: {sorted(tokens)}"
    assert len(tokens) == 4


def test_bad_robot_id_or_no_endpoint_exits_2_with_one_line(tmp_path):
    (tmp_path / "m.toml").write_text(MISSION)
    base = [*CAMS, "ros2-sim", "--mission", str(tmp_path / "m.toml")]
    for args, says in (
        (["--id", "nobody", "--listen", free_endpoint()], "mission ros2sim has no robot 'nobody'"),
        (["--id", "scout"], "no zenoh endpoint: give --listen EP and/or --connect EP"),
    ):
        done = subprocess.run(base + args, capture_output=True, text=True, cwd=ROOT, timeout=120)
        assert done.returncode == 2, done.stderr
        assert done.stderr == f"cams ros2-sim: {says}\n"


def test_sigterm_halts_and_exits_0(sim):
    """Last: it ends the shared process, at speed, with a final odometry at rest."""
    sim.drive(0.4, 0.0, 0.5)
    sim.proc.send_signal(signal.SIGTERM)
    assert sim.proc.wait(timeout=60) == 0, sim.log.read_text()
    assert sim.until_still(timeout=10)
    assert "stopped: " in sim.log.read_text()
    assert "Traceback" not in sim.log.read_text()
