"""rmw_zenoh's wire format (cams.net.ros2) against independent oracles.

The oracles are not cams.net.ros2: the hashes written in /work/shared/ros2-wire.md
and the examples of rmw_zenoh's docs/design.md, typed out here by hand, and a
minimal CDR reader and writer of this file's own (struct, 4-byte encapsulation
header, alignment counted from after the header). tests/test_ros2_sim.py uses
the same reader for what `cams ros2-sim` publishes.
"""

import itertools
import math
import queue
import struct
import time

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cams.net import ros2

TWIST_HASH = "RIHS01_9c45bf16fe0983d80e3cfe750d6835843d265a9a6c46bd2e609fcddde6fb8d2a"
ODOM_HASH = "RIHS01_3cc97dc7fb7502f8714462c526d369e35b603cfc34d946e3f2eda2766dfec6e0"
BATTERY_HASH = "RIHS01_4bee5dfce981c98faa6828b868307a0a73f992ed0789f374ee96c8f840e69741"
TF_HASH = "RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087"
STRING_HASH = "RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18"  # design.md
CDR_LE = b"\x00\x01\x00\x00"


# -- the test's own CDR -----------------------------------------------------------------
class Reader:
    """Classic CDR, little-endian: primitives aligned to their size from after the header."""

    def __init__(self, data: bytes):
        assert data[:4] == CDR_LE, data[:4].hex()
        self.buf, self.pos = data[4:], 0

    def take(self, fmt: str):
        size = struct.calcsize(fmt)
        self.pos += -self.pos % size
        (value,) = struct.unpack_from("<" + fmt, self.buf, self.pos)
        self.pos += size
        return value

    def string(self) -> str:
        n = self.take("I")
        raw = self.buf[self.pos : self.pos + n]
        self.pos += n
        assert len(raw) == n and raw.endswith(b"\0")
        return raw[:-1].decode()

    def floats(self, fmt: str, n: int) -> list:
        return [self.take(fmt) for _ in range(n)]

    def done(self) -> None:
        assert 0 <= len(self.buf) - self.pos < 4  # at most the final padding


class Writer:
    """The reader's mirror image."""

    def __init__(self):
        self.buf = bytearray()

    def put(self, fmt: str, value) -> None:
        size = struct.calcsize(fmt)
        self.buf += b"\0" * (-len(self.buf) % size)
        self.buf += struct.pack("<" + fmt, value)

    def string(self, text: str) -> None:
        raw = text.encode() + b"\0"
        self.put("I", len(raw))
        self.buf += raw

    def bytes(self) -> bytes:
        return CDR_LE + bytes(self.buf)


def read_header(r: Reader) -> tuple[int, int, str]:
    return r.take("i"), r.take("I"), r.string()


def parse_twist(data: bytes) -> tuple[list, list]:
    r = Reader(data)
    linear, angular = r.floats("d", 3), r.floats("d", 3)
    r.done()
    return linear, angular


def parse_odometry(data: bytes) -> dict:
    r = Reader(data)
    sec, nanosec, frame = read_header(r)
    out = {"sec": sec, "nanosec": nanosec, "frame_id": frame, "child_frame_id": r.string()}
    out["position"], out["orientation"] = r.floats("d", 3), r.floats("d", 4)
    out["pose_covariance"] = r.floats("d", 36)
    out["linear"], out["angular"] = r.floats("d", 3), r.floats("d", 3)
    out["twist_covariance"] = r.floats("d", 36)
    r.done()
    return out


BATTERY_FLOATS = ("voltage", "temperature", "current", "charge", "capacity", "design_capacity")


def parse_battery(data: bytes) -> dict:
    r = Reader(data)
    sec, nanosec, frame = read_header(r)
    out = {"sec": sec, "nanosec": nanosec, "frame_id": frame}
    for name in (*BATTERY_FLOATS, "percentage"):
        out[name] = r.take("f")
    for name in ("status", "health", "technology", "present"):
        out[name] = r.take("B")
    out["cell_voltage"] = r.floats("f", r.take("I"))
    out["cell_temperature"] = r.floats("f", r.take("I"))
    out["location"], out["serial_number"] = r.string(), r.string()
    r.done()
    return out


def yaw_of(q: list) -> float:
    x, y, z, w = q
    return math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


def write_twist(v: float, omega: float) -> bytes:
    w = Writer()
    for value in (v, 0.0, 0.0, 0.0, 0.0, omega):
        w.put("d", value)
    return w.bytes()


def write_odometry(sec, nanosec, frame, child, x, y, yaw, v, omega) -> bytes:
    w = Writer()
    w.put("i", sec)
    w.put("I", nanosec)
    w.string(frame)
    w.string(child)
    pose = [x, y, 0.0, 0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)] + [0.0] * 36
    for value in pose + [v, 0.0, 0.0, 0.0, 0.0, omega] + [0.0] * 36:
        w.put("d", value)
    return w.bytes()


def write_battery(sec, nanosec, voltage, percentage, charge, capacity, present) -> bytes:
    w = Writer()
    w.put("i", sec)
    w.put("I", nanosec)
    w.string("battery")
    for value in (voltage, 31.5, -2.0, charge, capacity, capacity, percentage):
        w.put("f", value)
    for value in (2, 1, 2, int(present)):  # discharging, good, Li-ion
        w.put("B", value)
    w.put("I", 2)
    w.put("f", 3.7)
    w.put("f", 3.8)
    w.put("I", 0)
    w.string("bay")
    w.string("SN-1")
    return w.bytes()


# -- keys and hashes --------------------------------------------------------------------
def test_jazzy_hashes_are_the_documented_ones():
    assert ros2.type_hash("geometry_msgs/msg/Twist", "jazzy") == TWIST_HASH
    assert ros2.type_hash("nav_msgs/msg/Odometry", "jazzy") == ODOM_HASH
    assert ros2.type_hash("sensor_msgs/msg/BatteryState", "jazzy") == BATTERY_HASH
    assert ros2.type_hash("tf2_msgs/msg/TFMessage", "jazzy") == TF_HASH
    assert ros2.type_hash("std_msgs/msg/String", "jazzy") == STRING_HASH


@pytest.mark.parametrize("distro", ["kilted", "rolling"])
def test_later_distros_hash_rihs01_and_humble_has_none(distro):
    hashed = ros2.type_hash("nav_msgs/msg/Odometry", distro)
    assert hashed.startswith("RIHS01_") and len(hashed) == 7 + 64
    assert set(hashed[7:]) <= set("0123456789abcdef")
    assert ros2.type_hash("geometry_msgs/msg/Twist", "humble") == "TypeHashNotSupported"


@pytest.mark.parametrize(
    ("msgtype", "distro", "says"),
    [
        ("geometry_msgs/msg/Twist", "iron", "unknown ROS 2 distro 'iron'"),
        ("geometry_msgs/msg/Twistt", "jazzy", "no message type"),
        ("geometry_msgs/Twist", "jazzy", "not a ROS 2 message type"),
        ("geometry_msgs/srv/Twist", "humble", "not a ROS 2 message type"),
    ],
)
def test_unknown_distro_or_type_is_a_value_error(msgtype, distro, says):
    with pytest.raises(ValueError, match=says):
        ros2.type_hash(msgtype, distro)
    with pytest.raises(ValueError, match=says):
        ros2.data_key(0, "/cmd_vel", msgtype, distro)


def test_data_keys_as_rmw_zenoh_and_the_bridge_write_them():
    twist = "geometry_msgs::msg::dds_::Twist_"
    assert ros2.data_key(0, "/cmd_vel", "geometry_msgs/msg/Twist", "jazzy") == (
        f"0/cmd_vel/{twist}/{TWIST_HASH}"
    )
    assert ros2.data_key(3, "/scout/cmd_vel/", "geometry_msgs/msg/Twist", "humble") == (
        f"3/scout/cmd_vel/{twist}/TypeHashNotSupported"
    )
    # design.md's own example
    assert ros2.data_key(0, "/robot1/chatter", "std_msgs/msg/String", "jazzy") == (
        f"0/robot1/chatter/std_msgs::msg::dds_::String_/{STRING_HASH}"
    )
    bridged = ros2.data_key(0, "/scout/cmd_vel", "geometry_msgs/msg/Twist", "jazzy", "ros2dds")
    assert bridged == "scout/cmd_vel"
    assert ros2.dds_type("nav_msgs/msg/Odometry") == "nav_msgs::msg::dds_::Odometry_"
    assert ros2.qualify("cmd_vel", "/scout") == "/scout/cmd_vel"
    assert ros2.qualify("cmd_vel", "") == ros2.qualify("cmd_vel", "/") == "/cmd_vel"
    assert ros2.qualify("/odom", "/scout") == "/odom"


@pytest.mark.parametrize(
    ("domain", "topic", "bridge"),
    [(0, "/a//b", None), (0, "/*", None), (0, "", None), (0, "/1st", None), (-1, "/a", None)]
    + [(True, "/a", None), (0, "/a", "dds")],
)
def test_bad_key_parts_are_value_errors(domain, topic, bridge):
    with pytest.raises(ValueError):
        ros2.data_key(domain, topic, "geometry_msgs/msg/Twist", "jazzy", bridge)


# -- attachment -------------------------------------------------------------------------
def test_attachment_is_33_bytes_as_design_md_lays_it_out():
    gid = bytes(range(16))
    data = ros2.attachment(7, 1_700_000_000_123_456_789, gid)
    assert len(data) == 33
    assert int.from_bytes(data[0:8], "little", signed=True) == 7
    assert int.from_bytes(data[8:16], "little", signed=True) == 1_700_000_000_123_456_789
    assert data[16] == 0x10 and data[17:] == gid
    assert ros2.parse_attachment(data) == (7, 1_700_000_000_123_456_789, gid)
    assert ros2.parse_attachment(struct.pack("<qqB16s", -1, -2, 16, gid)) == (-1, -2, gid)


@pytest.mark.parametrize(
    "data",
    [b"", bytes(32), bytes(34), struct.pack("<qqB16s", 1, 2, 15, bytes(16))]
    + [struct.pack("<qq", 1, 2) + bytes([16]) + bytes(15)],
)
def test_a_wrong_attachment_is_a_value_error(data):
    with pytest.raises(ValueError):
        ros2.parse_attachment(data)


def test_attachment_refuses_a_short_gid_and_a_huge_number():
    with pytest.raises(ValueError, match="16 bytes"):
        ros2.attachment(1, 2, bytes(15))
    with pytest.raises(ValueError):
        ros2.attachment(2**63, 2, bytes(16))


# -- liveliness tokens ------------------------------------------------------------------
ZID = "aac3178e146ba6f1fc6e6a4085e77f21"


def test_tokens_are_design_md_examples():
    assert ros2.node_token(2, ZID, 0, "", "listener") == f"@ros2_lv/2/{ZID}/0/0/NN/%/%/listener"
    sub = ros2.entity_token(
        2, ZID, 0, 10, "MS", "/", "listener", "/chatter", "std_msgs/msg/String", "jazzy"
    )
    assert sub == (
        f"@ros2_lv/2/{ZID}/0/10/MS/%/%/listener/%chatter/std_msgs::msg::dds_::String_/"
        f"{STRING_HASH}/::,10:,:,:,,"
    )
    talker = "8b20917502ee955ac4476e0266340d5c"
    depth7 = "::,7:,:,:,,"
    pub = ros2.entity_token(
        2, talker, 0, 10, "MP", "", "talker", "chatter", "std_msgs/msg/String", "jazzy", depth7
    )
    assert pub == (
        f"@ros2_lv/2/{talker}/0/10/MP/%/%/talker/%chatter/std_msgs::msg::dds_::String_/"
        f"{STRING_HASH}/::,7:,:,:,,"
    )


def test_tokens_mangle_namespace_topic_and_enclave():
    node = ros2.node_token(0, ZID, 3, "/site/scout", "base", enclave="/secure/scout")
    assert node == f"@ros2_lv/0/{ZID}/3/3/NN/%secure%scout/%site%scout/base"
    pub = ros2.entity_token(
        0, ZID, 3, 4, "MP", "/scout", "base", "odom", "nav_msgs/msg/Odometry", "humble"
    )
    assert pub == (
        f"@ros2_lv/0/{ZID}/3/4/MP/%/%scout/base/%scout%odom/nav_msgs::msg::dds_::Odometry_/"
        "TypeHashNotSupported/::,10:,:,:,,"
    )
    with pytest.raises(ValueError, match="MP .* or MS"):
        ros2.entity_token(0, ZID, 3, 4, "SS", "/", "base", "x", "std_msgs/msg/String", "jazzy")
    with pytest.raises(ValueError, match="node name"):
        ros2.node_token(0, ZID, 3, "/", "my/node")


# -- CDR ---------------------------------------------------------------------------------
CODEC = ros2.Codec("jazzy")


def test_twist_in_both_directions():
    linear, angular = parse_twist(CODEC.encode_twist(ros2.Twist2D(0.75, -0.5)))
    assert linear == [0.75, 0.0, 0.0] and angular == [0.0, 0.0, -0.5]
    assert CODEC.decode_twist(write_twist(-0.25, 1.5)) == ros2.Twist2D(-0.25, 1.5)


def test_odometry_in_both_directions():
    odom = ros2.Odom(1_700_000_001_250_000_000, "odom", "base_link", 1.5, -2.0, 2.5, 0.4, -0.3)
    got = parse_odometry(CODEC.encode_odom(odom))
    assert (got["sec"], got["nanosec"]) == (1_700_000_001, 250_000_000)
    assert (got["frame_id"], got["child_frame_id"]) == ("odom", "base_link")
    assert got["position"] == [1.5, -2.0, 0.0]
    assert got["orientation"][:2] == [0.0, 0.0] and math.isclose(yaw_of(got["orientation"]), 2.5)
    assert got["linear"] == [0.4, 0.0, 0.0] and got["angular"] == [0.0, 0.0, -0.3]
    assert got["pose_covariance"] == [0.0] * 36 == got["twist_covariance"]
    back = CODEC.decode_odom(write_odometry(12, 5, "map", "robot", 3.0, 4.0, -1.0, 0.5, 0.1))
    assert back == ros2.Odom(12_000_000_005, "map", "robot", 3.0, 4.0, back.yaw, 0.5, 0.1)
    assert math.isclose(back.yaw, -1.0)


def test_battery_state_in_both_directions():
    battery = ros2.Battery(2_000_000_007, 24.5, 0.75, 15.0, 20.0, True)
    got = parse_battery(CODEC.encode_battery(battery))
    assert (got["sec"], got["nanosec"]) == (2, 7)
    assert (got["voltage"], got["percentage"], got["charge"], got["capacity"]) == (
        24.5,
        0.75,
        15.0,
        20.0,
    )
    assert got["present"] == 1 and got["cell_voltage"] == [] == got["cell_temperature"]
    assert all(math.isnan(got[k]) for k in ("temperature", "current", "design_capacity"))
    back = CODEC.decode_battery(write_battery(3, 4, 23.5, 0.5, 10.0, 20.0, False))
    assert back == ros2.Battery(3_000_000_004, 23.5, 0.5, 10.0, 20.0, False)


def test_malformed_payloads_are_value_errors():
    good = CODEC.encode_odom(ros2.Odom(1, "odom", "base_link", 0, 0, 0, 0, 0))
    for bad in [b"", CDR_LE, good[:-40], good + bytes(8), b"\xff\xff" + good[2:], b"\0" * 9]:
        for decode in (CODEC.decode_twist, CODEC.decode_odom, CODEC.decode_battery):
            with pytest.raises(ValueError):
                decode(bad)
    with pytest.raises(ValueError, match="not finite"):
        CODEC.decode_twist(write_twist(math.nan, 0.0))
    with pytest.raises(ValueError, match="not finite"):
        CODEC.decode_odom(write_odometry(1, 2, "odom", "b", math.inf, 0, 0, 0, 0))
    with pytest.raises(ValueError):
        CODEC.encode_odom(ros2.Odom(2**80, "odom", "base_link", 0, 0, 0, 0, 0))


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=800))
def test_any_bytes_decode_or_raise_value_error(data):
    for decode in (CODEC.decode_twist, CODEC.decode_odom, CODEC.decode_battery):
        try:
            decode(CDR_LE + data)
        except ValueError:
            pass


FINITE = st.floats(allow_nan=False, allow_infinity=False, min_value=-1e9, max_value=1e9)
NAMES = st.text(alphabet="abcdefghijklmnopqrstuvwxyz_/", max_size=20)
STAMPS = st.integers(min_value=-(2**31) * 10**9, max_value=(2**31 - 1) * 10**9)


@settings(max_examples=200, deadline=None)
@given(FINITE, FINITE)
def test_twist_round_trip(v, omega):
    assert CODEC.decode_twist(CODEC.encode_twist(ros2.Twist2D(v, omega))) == ros2.Twist2D(v, omega)


@settings(max_examples=200, deadline=None)
@given(STAMPS, NAMES, NAMES, FINITE, FINITE, st.floats(-3.14, 3.14), FINITE, FINITE)
def test_odom_round_trip(stamp, frame, child, x, y, yaw, v, omega):
    odom = ros2.Odom(stamp, frame, child, x, y, yaw, v, omega)
    back = CODEC.decode_odom(CODEC.encode_odom(odom))
    assert math.isclose(back.yaw, yaw, abs_tol=1e-12)
    assert back == ros2.Odom(stamp, frame, child, x, y, back.yaw, v, omega)


# -- a node on a real zenoh session ------------------------------------------------------
def until_heard(send, heard: queue.SimpleQueue, timeout: float = 10.0):
    """Send until something is heard (a new subscriber takes a moment to be known): it."""
    for _ in range(round(timeout / 0.1)):
        send()
        try:
            return heard.get(timeout=0.1)
        except queue.Empty:
            pass
    raise AssertionError("nothing heard")


def tokens(session) -> set[str]:
    return {str(r.ok.key_expr) for r in session.liveliness().get("@ros2_lv/**") if r.ok}


def test_node_publishes_with_attachment_and_declares_its_graph(sessions):
    host, peer = sessions
    node = ros2.Ros2Node(host, name="base", namespace="/scout", domain=4)
    heard, got = queue.SimpleQueue(), queue.SimpleQueue()
    key = f"4/scout/cmd_vel/geometry_msgs::msg::dds_::Twist_/{TWIST_HASH}"
    raw = peer.declare_subscriber(key, lambda s: heard.put((s.payload.to_bytes(), s.attachment)))
    node.subscriber("odom", "nav_msgs/msg/Odometry", lambda p, stamp: got.put((p, stamp)))
    pub = node.publisher("cmd_vel", "geometry_msgs/msg/Twist")
    try:
        zid = str(host.info.zid())
        graph = tokens(peer)
        assert f"@ros2_lv/4/{zid}/{node.nid}/{node.nid}/NN/%/%scout/base" in graph
        kinds = sorted(t.split("/")[5] + " " + t.split("/")[9] for t in graph if "/NN/" not in t)
        assert kinds == ["MP %scout%cmd_vel", "MS %scout%odom"]
        puts = itertools.count(1)

        def send():
            next(puts)
            pub.put(CODEC.encode_twist(ros2.Twist2D(0.5, 0.1)))

        payload, att = until_heard(send, heard)
        assert parse_twist(payload) == ([0.5, 0.0, 0.0], [0.0, 0.0, 0.1])
        seq, stamp, gid = ros2.parse_attachment(att.to_bytes())
        assert gid == pub.gid and abs(stamp - time.time_ns()) < 60e9
        send()
        seqs, last = [seq], next(puts) - 1
        while seqs[-1] != last:
            seqs.append(ros2.parse_attachment(heard.get(timeout=10)[1].to_bytes())[0])
        assert seqs == sorted(set(seqs)) and seqs[0] >= 1  # from 1, one more per put
        odom_key = f"4/scout/odom/nav_msgs::msg::dds_::Odometry_/{ODOM_HASH}"
        sample = write_odometry(1, 2, "odom", "base_link", 1, 2, 0, 0, 0)
        stamped = ros2.attachment(9, 123, bytes(16))
        assert until_heard(lambda: peer.put(odom_key, sample, attachment=stamped), got) == (
            sample,
            123,
        )
        peer.put(odom_key, sample)  # no attachment: the callback is told so (None)
        while (item := got.get(timeout=10))[1] is not None:
            pass
        assert item == (sample, None)
    finally:
        raw.undeclare()
        node.close()
    assert tokens(peer) == set()


def test_bridged_node_sends_bare_samples_on_the_ros_name_and_no_tokens(sessions):
    host, peer = sessions
    node = ros2.Ros2Node(host, name="base", namespace="/scout", bridge="ros2dds")
    heard = queue.SimpleQueue()
    raw = peer.declare_subscriber("scout/cmd_vel", lambda s: heard.put(s.attachment))
    pub = node.publisher("cmd_vel", "geometry_msgs/msg/Twist")
    try:
        assert pub.key == "scout/cmd_vel" and pub.token_key is None
        assert until_heard(lambda: pub.put(CODEC.encode_twist(ros2.Twist2D(0.1, 0))), heard) is None
        assert tokens(peer) == set()
    finally:
        raw.undeclare()
        node.close()
