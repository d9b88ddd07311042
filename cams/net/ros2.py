"""ROS 2 over Zenoh: the whole wire contract with rmw_zenoh, in one place.

CAMS talks to ROS 2 robots (rmw_zenoh, or DDS behind zenoh-bridge-ros2dds) over plain
zenoh, with no ROS installed. Whatever must match rmw_zenoh byte for byte is here and
nowhere else, to be checked against its ``docs/design.md`` and sources in one file:
data keys, the attachment, liveliness tokens, and CDR payloads (through rosbags).
"""

from __future__ import annotations

import contextlib
import functools
import itertools
import math
import os
import re
import struct
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import zenoh
from rosbags.typesys import Stores, get_typestore
from rosbags.typesys.store import Typestore

DISTROS = ("humble", "jazzy", "kilted", "rolling")
#: rosbags' message definitions per distro; rolling's are those of its next release.
_STORES = {
    "humble": Stores.ROS2_HUMBLE,
    "jazzy": Stores.ROS2_JAZZY,
    "kilted": Stores.ROS2_KILTED,
    "rolling": Stores.ROS2_LYRICAL,
}
#: What rmw_zenoh on Humble (which has no type hashes) puts where the hash goes.
NO_TYPE_HASH = "TypeHashNotSupported"
BRIDGES = ("ros2dds",)  # zenoh-bridge-ros2dds: the ROS name is the key, no attachment
#: rmw_zenoh's compact QoS of an entity whose QoS is its default (reliable, volatile,
#: keep last, infinite durations) but for a depth of 10: a field is empty where it
#: equals the default (``qos_to_keyexpr`` in liveliness_utils.cpp).
QOS_DEFAULT_DEPTH10 = "::,10:,:,:,,"
GID_SIZE = 16
_ATTACHMENT = struct.Struct("<qqB16s")  # sequence number, source timestamp (ns), GID
_MSGTYPE = re.compile(r"([A-Za-z][A-Za-z0-9_]*)/msg/([A-Z][A-Za-z0-9]*)")
_NAME = re.compile(r"(/[A-Za-z_][A-Za-z0-9_]*)+")  # a fully qualified ROS name
_NODE = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")
TWIST = "geometry_msgs/msg/Twist"
ODOMETRY = "nav_msgs/msg/Odometry"
BATTERY_STATE = "sensor_msgs/msg/BatteryState"
_ids = itertools.count()  # node and entity ids: unique in the process, so in each session
OnSample = Callable[[bytes, int | None], None]  # (CDR payload, attachment's source stamp ns)


@functools.cache
def _typestore(distro: str) -> Typestore:
    if distro not in _STORES:
        raise ValueError(f"unknown ROS 2 distro {distro!r}: expected one of {', '.join(DISTROS)}")
    return get_typestore(_STORES[distro])


def _bridge(bridge: str | None) -> str | None:
    if bridge is not None and bridge not in BRIDGES:
        raise ValueError(f"unknown bridge {bridge!r}: expected one of {', '.join(BRIDGES)}")
    return bridge


def _known(msgtype: str, distro: str) -> Typestore:
    """The distro's type store, once it is known to define ``msgtype``."""
    store = _typestore(distro)
    if dds_type(msgtype) and msgtype not in store.types:
        raise ValueError(f"ROS 2 {distro} has no message type {msgtype!r}")
    return store


@functools.cache
def type_hash(msgtype: str, distro: str) -> str:
    """The type hash rmw_zenoh puts in keys and tokens: ``RIHS01_<64 hex>`` (REP 2016).

    Args:
        msgtype: e.g. ``geometry_msgs/msg/Twist``.
        distro: one of :data:`DISTROS`; Humble has no hashes: ``TypeHashNotSupported``.

    Raises:
        ValueError: an unknown distro or message type.
    """
    store = _known(msgtype, distro)
    return NO_TYPE_HASH if distro == "humble" else store.hash_rihs01(msgtype)


def dds_type(msgtype: str) -> str:
    """The DDS name rmw_zenoh uses for a message type: ``geometry_msgs::msg::dds_::Twist_``."""
    found = _MSGTYPE.fullmatch(msgtype)
    if found is None:
        raise ValueError(f"{msgtype!r} is not a ROS 2 message type like geometry_msgs/msg/Twist")
    return f"{found[1]}::msg::dds_::{found[2]}_"


def _namespace(namespace: str) -> str:
    """A node namespace as rcl gives it: absolute, no trailing '/' (the root is '/')."""
    ns = "/" + namespace.strip("/")
    if ns != "/" and _NAME.fullmatch(ns) is None:
        raise ValueError(f"{namespace!r} is not a ROS 2 namespace like /scout")
    return ns


def robot_namespace(robot_id: str) -> str:
    """The ROS namespace of a mission robot by default: ``/<id>``, ``-`` made ``_`` (ROS names)."""
    return "/" + robot_id.replace("-", "_")


def qualify(topic: str, namespace: str) -> str:
    """The fully qualified topic name: a relative one (``cmd_vel``) is under the namespace.

    Raises:
        ValueError: not a ROS 2 name (``~`` and substitutions are not supported).
    """
    ns = _namespace(namespace)
    name = topic if topic.startswith("/") else f"{ns.rstrip('/')}/{topic}"
    if _NAME.fullmatch(name) is None:
        raise ValueError(f"{topic!r} is not a ROS 2 topic name like cmd_vel or /scout/odom")
    return name


def data_key(domain: int, topic: str, msgtype: str, distro: str, bridge: str | None = None) -> str:
    """The zenoh key of a fully qualified topic's samples (``ROS_DOMAIN_ID`` ``domain``).

    rmw_zenoh: ``<domain>/<topic>/<pkg>::msg::dds_::<Type>_/<type hash>``, the topic
    without its leading and trailing '/'; with ``bridge="ros2dds"``
    (zenoh-bridge-ros2dds) just the topic without its leading '/'.

    Raises:
        ValueError: a bad domain, topic, type, distro or bridge.
    """
    if isinstance(domain, bool) or not isinstance(domain, int) or domain < 0:
        raise ValueError(f"a ROS domain id is a whole number >= 0, not {domain!r}")
    name = qualify("/" + topic.strip("/"), "/").strip("/")
    hashed = type_hash(msgtype, distro)
    return name if _bridge(bridge) else f"{domain}/{name}/{dds_type(msgtype)}/{hashed}"


def attachment(seq: int, stamp_ns: int, gid: bytes) -> bytes:
    """The 33-byte attachment rmw_zenoh requires on every sample.

    int64 LE sequence number, int64 LE source timestamp (ns since the epoch), the
    GID's length (16) as one byte, the 16-byte publisher GID.

    Raises:
        ValueError: a GID not of 16 bytes, or a number beyond int64.
    """
    if len(gid) != GID_SIZE:
        raise ValueError(f"a publisher GID is {GID_SIZE} bytes, not {len(gid)}")
    try:
        return _ATTACHMENT.pack(seq, stamp_ns, GID_SIZE, gid)
    except struct.error as exc:
        raise ValueError(f"attachment: {exc}") from None


def parse_attachment(data: bytes) -> tuple[int, int, bytes]:
    """(sequence number, source timestamp in ns, GID) of an attachment.

    Raises:
        ValueError: not 33 bytes, or the GID's length prefix is not 16.
    """
    if len(data) != _ATTACHMENT.size:
        raise ValueError(f"an rmw_zenoh attachment is {_ATTACHMENT.size} bytes, not {len(data)}")
    seq, stamp, size, gid = _ATTACHMENT.unpack(data)
    if size != GID_SIZE:
        raise ValueError(f"attachment GID length prefix is {size}, not {GID_SIZE}")
    return seq, stamp, gid


def _mangle(name: str) -> str:
    """A name inside a liveliness token: every '/' becomes '%'; an empty one is '%'."""
    return (name or "/").replace("/", "%")


def _node_path(namespace: str, node: str, enclave: str) -> str:
    """``<enclave>/<namespace>/<node>`` of a liveliness token, names mangled."""
    if _NODE.fullmatch(node) is None:
        raise ValueError(f"{node!r} is not a ROS 2 node name like base")
    return f"{_mangle(enclave)}/{_mangle(_namespace(namespace))}/{node}"


def node_token(
    domain: int, zid: str, nid: int, namespace: str, node: str, enclave: str = ""
) -> str:
    """A node's liveliness token: ``@ros2_lv/<domain>/<zid>/<nid>/<nid>/NN/<enclave>/<ns>/<node>``.

    Raises:
        ValueError: a bad namespace or node name.
    """
    return f"@ros2_lv/{domain}/{zid}/{nid}/{nid}/NN/{_node_path(namespace, node, enclave)}"


def entity_token(
    domain: int,
    zid: str,
    nid: int,
    eid: int,
    kind: str,
    namespace: str,
    node: str,
    topic: str,
    msgtype: str,
    distro: str,
    qos: str = QOS_DEFAULT_DEPTH10,
    enclave: str = "",
) -> str:
    """A publisher's (``MP``) or subscription's (``MS``) liveliness token.

    ``@ros2_lv/<domain>/<zid>/<nid>/<eid>/<kind>/<enclave>/<ns>/<node>/<topic>/<dds type>/
    <hash>/<qos>``, names mangled; a relative topic is under the namespace.

    Raises:
        ValueError: a bad kind, name, type or distro.
    """
    if kind not in ("MP", "MS"):
        raise ValueError(f"entity kind must be MP (publisher) or MS (subscription), not {kind!r}")
    node_path = _node_path(namespace, node, enclave)
    topic_path = f"{_mangle(qualify(topic, namespace))}/{dds_type(msgtype)}"
    hashed = type_hash(msgtype, distro)
    return f"@ros2_lv/{domain}/{zid}/{nid}/{eid}/{kind}/{node_path}/{topic_path}/{hashed}/{qos}"


@dataclass(frozen=True)
class Twist2D:
    """A planar velocity command: forward speed (m/s), turn rate (rad/s)."""

    v: float
    omega: float


@dataclass(frozen=True)
class Odom:
    """Planar odometry: pose in ``frame_id``, velocity in ``child_frame_id`` (the body)."""

    stamp_ns: int
    frame_id: str
    child_frame_id: str
    x: float
    y: float
    yaw: float
    v: float
    omega: float


@dataclass(frozen=True)
class Battery:
    """A battery reading as sensor_msgs/BatteryState has it (percentage in 0..1, Ah)."""

    stamp_ns: int
    voltage: float
    percentage: float
    charge: float
    capacity: float
    present: bool


class Codec:
    """CDR (little-endian, with its encapsulation header) of the messages CAMS exchanges.

    rosbags serialises with the distro's own message definitions. Decoding a
    malformed payload raises ValueError and nothing else, so that a caller can drop
    and count it; so does a Twist or an Odometry with a value that is not finite.
    Encoding a stamp beyond ROS time (int32 seconds) raises ValueError.
    """

    def __init__(self, distro: str):
        self.distro = distro
        self._store = _typestore(distro)
        self._t = self._store.types

    def _encode(self, message: object, msgtype: str) -> bytes:
        try:
            return bytes(self._store.serialize_cdr(message, msgtype, little_endian=True))
        except struct.error as exc:  # a stamp beyond ROS time's int32 seconds
            raise ValueError(f"{msgtype}: {exc}") from None

    def _decode(self, data: bytes, msgtype: str) -> Any:
        try:
            return self._store.deserialize_cdr(data, msgtype)
        except Exception as exc:  # remote bytes: any failure to read them is a bad payload
            raise ValueError(f"malformed {msgtype}: {exc}") from None

    def _vector(self, x: float = 0.0, y: float = 0.0, z: float = 0.0) -> Any:
        return self._t["geometry_msgs/msg/Vector3"](x=float(x), y=float(y), z=float(z))

    def _header(self, stamp_ns: int, frame_id: str) -> Any:
        sec, nanosec = divmod(int(stamp_ns), 1_000_000_000)
        stamp = self._t["builtin_interfaces/msg/Time"](sec=sec, nanosec=nanosec)
        return self._t["std_msgs/msg/Header"](stamp=stamp, frame_id=frame_id)

    def encode_twist(self, t: Twist2D) -> bytes:
        """A geometry_msgs/Twist: linear.x = v, angular.z = omega, the rest zero."""
        twist = self._t[TWIST](linear=self._vector(t.v), angular=self._vector(z=t.omega))
        return self._encode(twist, TWIST)

    def decode_twist(self, data: bytes) -> Twist2D:
        """The planar part of a geometry_msgs/Twist (linear.x, angular.z).

        Raises:
            ValueError: malformed, or v or omega not finite.
        """
        m = self._decode(data, TWIST)
        return Twist2D(*_finite(TWIST, m.linear.x, m.angular.z))

    def encode_odom(self, o: Odom) -> bytes:
        """A nav_msgs/Odometry: z = 0, yaw a quaternion about z, zero covariances."""
        t = self._t
        point = t["geometry_msgs/msg/Point"](x=float(o.x), y=float(o.y), z=0.0)
        half = 0.5 * o.yaw
        turn = t["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=math.sin(half), w=math.cos(half))
        pose = t["geometry_msgs/msg/Pose"](position=point, orientation=turn)
        twist = t[TWIST](linear=self._vector(o.v), angular=self._vector(z=o.omega))
        odom = t[ODOMETRY](
            header=self._header(o.stamp_ns, o.frame_id),
            child_frame_id=o.child_frame_id,
            pose=t["geometry_msgs/msg/PoseWithCovariance"](pose=pose, covariance=np.zeros(36)),
            twist=t["geometry_msgs/msg/TwistWithCovariance"](twist=twist, covariance=np.zeros(36)),
        )
        return self._encode(odom, ODOMETRY)

    def decode_odom(self, data: bytes) -> Odom:
        """The planar part of a nav_msgs/Odometry; yaw from the quaternion.

        Raises:
            ValueError: malformed, or a pose or velocity value not finite.
        """
        m = self._decode(data, ODOMETRY)
        p, q, tw = m.pose.pose.position, m.pose.pose.orientation, m.twist.twist
        yaw = math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))
        x, y, yaw, v, omega = _finite(ODOMETRY, p.x, p.y, yaw, tw.linear.x, tw.angular.z)
        return Odom(_stamp(m.header), m.header.frame_id, m.child_frame_id, x, y, yaw, v, omega)

    def encode_battery(self, b: Battery) -> bytes:
        """A sensor_msgs/BatteryState; what Battery does not hold is NaN, empty or unknown."""
        unmeasured = dict.fromkeys(("temperature", "current", "design_capacity"), math.nan)
        unknown = dict.fromkeys(("status", "health", "technology"), 0)
        state = self._t[BATTERY_STATE](
            header=self._header(b.stamp_ns, ""),
            voltage=b.voltage,
            charge=b.charge,
            capacity=b.capacity,
            percentage=b.percentage,
            present=bool(b.present),
            **unmeasured,
            **{f"power_supply_{k}": v for k, v in unknown.items()},
            cell_voltage=np.zeros(0, np.float32),
            cell_temperature=np.zeros(0, np.float32),
            location="",
            serial_number="",
        )
        return self._encode(state, BATTERY_STATE)

    def decode_battery(self, data: bytes) -> Battery:
        """What Battery holds of a sensor_msgs/BatteryState (unmeasured values are NaN).

        Raises:
            ValueError: malformed.
        """
        m = self._decode(data, BATTERY_STATE)
        volts, share, charge, capacity = (
            float(v) for v in (m.voltage, m.percentage, m.charge, m.capacity)
        )
        return Battery(_stamp(m.header), volts, share, charge, capacity, bool(m.present))


def _finite(msgtype: str, *values: float) -> list[float]:
    out = [float(v) for v in values]
    if not all(map(math.isfinite, out)):
        raise ValueError(f"{msgtype} with a value that is not finite: {out}")
    return out


def _stamp(header: Any) -> int:
    return int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)


def _undeclare(*entities: Any) -> None:
    """Undeclare zenoh entities; one gone already with a closed session is fine."""
    for entity in entities:
        if entity is not None:
            with contextlib.suppress(zenoh.ZError):
                entity.undeclare()


class Ros2Publisher:
    """One topic's zenoh publisher, its ``MP`` liveliness token (None: bridged) and its GID."""

    def __init__(self, session: zenoh.Session, key: str, token: str | None):
        self.key, self.token_key, self.gid = key, token, os.urandom(GID_SIZE)
        self._seq = itertools.count(1)
        # rmw_zenoh's publisher of a keep-last topic: reliable, dropping under congestion
        self._pub = session.declare_publisher(
            key,
            reliability=zenoh.Reliability.RELIABLE,
            congestion_control=zenoh.CongestionControl.DROP,
        )
        self._token = None if token is None else session.liveliness().declare_token(token)

    def put(self, payload: bytes) -> None:
        """Send a CDR payload, with the attachment (sequence from 1, stamp now) unless bridged."""
        if self.token_key is None:
            self._pub.put(payload)
        else:
            self._pub.put(payload, attachment=attachment(next(self._seq), time.time_ns(), self.gid))

    def undeclare(self) -> None:
        """Undeclare the token and the publisher."""
        _undeclare(self._token, self._pub)


class Ros2Subscriber:
    """One topic's zenoh subscriber and its ``MS`` liveliness token (None: bridged)."""

    def __init__(self, session: zenoh.Session, key: str, token: str | None, on_sample: OnSample):
        self.key, self.token_key = key, token

        def deliver(sample: zenoh.Sample) -> None:
            stamp = None
            if token is not None and sample.attachment is not None:
                with contextlib.suppress(ValueError):
                    stamp = parse_attachment(sample.attachment.to_bytes())[1]
            on_sample(sample.payload.to_bytes(), stamp)

        self._sub = session.declare_subscriber(key, deliver)
        self._token = None if token is None else session.liveliness().declare_token(token)

    def undeclare(self) -> None:
        """Undeclare the token and the subscriber."""
        _undeclare(self._token, self._sub)


class Ros2Node:
    """A ROS 2 node on a zenoh session, as rmw_zenoh (or zenoh-bridge-ros2dds) sees one.

    Declares the node's liveliness token (none with a bridge, which speaks for
    its DDS nodes itself). Topic names without a leading '/' are under the
    namespace. The session stays the caller's: :meth:`close` undeclares only what
    the node declared.

    Raises:
        ValueError: a bad name, namespace, domain, distro or bridge.
    """

    def __init__(
        self,
        session: zenoh.Session,
        *,
        name: str,
        namespace: str,
        domain: int = 0,
        distro: str = "jazzy",
        bridge: str | None = None,
    ):
        _typestore(distro)
        self.session, self.name, self.domain = session, name, domain
        self.namespace, self.distro, self.bridge = _namespace(namespace), distro, _bridge(bridge)
        self.zid, self.nid = str(session.info.zid()), next(_ids)
        token = node_token(domain, self.zid, self.nid, namespace, name)
        self.token_key = None if bridge else token
        self._token = None if bridge else session.liveliness().declare_token(token)
        self._entities: list[Ros2Publisher | Ros2Subscriber] = []

    def _keys(self, topic: str, msgtype: str, kind: str) -> tuple[str, str | None]:
        name = qualify(topic, self.namespace)
        key = data_key(self.domain, name, msgtype, self.distro, self.bridge)
        if self.bridge:
            return key, None
        who = (self.domain, self.zid, self.nid, next(_ids), kind, self.namespace, self.name)
        return key, entity_token(*who, name, msgtype, self.distro)

    def publisher(self, topic: str, msgtype: str) -> Ros2Publisher:
        """Declare a publisher of ``msgtype`` on ``topic`` (and its ``MP`` token)."""
        publisher = Ros2Publisher(self.session, *self._keys(topic, msgtype, "MP"))
        self._entities.append(publisher)
        return publisher

    def subscriber(self, topic: str, msgtype: str, on_sample: OnSample) -> Ros2Subscriber:
        """Declare a subscriber of ``msgtype`` on ``topic`` (and its ``MS`` token).

        ``on_sample(payload, stamp_ns)`` runs on one of zenoh's threads: it must only
        enqueue. ``stamp_ns`` is the attachment's source timestamp, or None when the
        sample had no valid attachment (always with a bridge): an rmw_zenoh
        subscriber would drop such a sample.
        """
        subscriber = Ros2Subscriber(self.session, *self._keys(topic, msgtype, "MS"), on_sample)
        self._entities.append(subscriber)
        return subscriber

    def close(self) -> None:
        """Undeclare every publisher, subscriber and token of the node."""
        for entity in reversed(self._entities):
            entity.undeclare()
        self._entities.clear()
        _undeclare(self._token)
        self._token = None
