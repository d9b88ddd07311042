"""``ros2``: a ROS 2 robot over rmw_zenoh (or DDS behind zenoh-bridge-ros2dds).

The driver publishes ``geometry_msgs/Twist`` on the robot's ``cmd_vel`` and
subscribes its ``nav_msgs/Odometry`` (``odom``) and
``sensor_msgs/BatteryState`` (``battery_state``); the wire format is
:mod:`cams.net.ros2`'s. Frames: the robot's ``odom`` frame starts where the
mission says the robot starts (``[[robots]] start``), so a mission pose is the
start pose composed with the odometry pose. Tracking closes its loop on the
odometry as it arrives: each fresh sample wakes the node for a control step
(:meth:`Ros2Driver.fresh`). Odometry older than ``odom_timeout`` stops the
robot (zero velocity until a fresh sample comes) and :meth:`trouble` says why.
"""

from __future__ import annotations

import collections
import math
import time
from dataclasses import dataclass

import zenoh

from cams.config.schema import NON_NEGATIVE, POSITIVE, spec
from cams.drivers.driver import Driver, DriverRobot, Odometry, Stamped
from cams.net.bus import BusConfig
from cams.net.ros2 import (
    BATTERY_STATE,
    BRIDGES,
    DISTROS,
    ODOMETRY,
    TWIST,
    Battery,
    Codec,
    Odom,
    Ros2Node,
    Twist2D,
    robot_namespace,
)
from cams.world.kinematics import Pose

WH = 3600.0  # J per watt-hour


@dataclass(frozen=True, kw_only=True)
class Ros2Params:
    """``[robots.driver]`` of a ROS 2 robot."""

    namespace: str | None = spec(None, doc="the robot's ROS namespace (default: /<robot id>)")
    node: str = spec("cams", pattern=r"[A-Za-z_][A-Za-z0-9_]*", doc="the CAMS node's ROS name")
    domain: int = spec(0, min=0, max=232, doc="ROS_DOMAIN_ID")
    distro: str = spec("jazzy", choices=DISTROS, doc="the robot's ROS 2 release")
    connect: str | None = spec(
        None,
        pattern=r"[a-z]+/.+",
        doc="endpoint of the robot's zenoh router (rmw_zenohd); default: the CAMS bus itself",
    )
    bridge: str | None = spec(None, choices=BRIDGES, doc="ros2dds: DDS behind the bridge")
    cmd_vel: str = spec("cmd_vel", doc="velocity command topic")
    odom: str = spec("odom", doc="odometry topic")
    battery_state: str = spec("battery_state", doc="battery topic")
    odom_timeout: float = spec(0.5, **POSITIVE, doc="wall s: older odometry stops the robot")
    lost_after: float = spec(
        5.0, **POSITIVE, doc="wall s without odometry before the robot leaves the team (lost)"
    )
    join_timeout: float = spec(10.0, **NON_NEGATIVE, doc="wall s to reach `connect`")


class Ros2Driver(Driver):
    """A ROS 2 base driven with ``cmd_vel`` and watched through ``odom``."""

    Params = Ros2Params
    params: Ros2Params

    def setup(self, robot: DriverRobot) -> None:
        """Join the robot's zenoh (``connect``, else the CAMS bus) and declare the topics."""
        super().setup(robot)
        p = self.params
        self._own: zenoh.Session | None = None
        session = robot.session
        if p.connect is not None:
            config = BusConfig(mode="client", connect=(p.connect,), connect_timeout=p.join_timeout)
            session = self._own = zenoh.open(config.to_zenoh())
        self.codec = Codec(p.distro)
        self.node = Ros2Node(
            session,
            name=p.node,
            namespace=p.namespace or robot_namespace(robot.id),
            domain=p.domain,
            distro=p.distro,
            bridge=p.bridge,
        )
        self._inbox: collections.deque[tuple[str, bytes, float]] = collections.deque(maxlen=64)
        self._wake = robot.wake
        self._cmd = self.node.publisher(p.cmd_vel, TWIST)
        self.node.subscriber(p.odom, ODOMETRY, lambda data, _: self._enqueue("odom", data))
        self.node.subscriber(
            p.battery_state, BATTERY_STATE, lambda data, _: self._enqueue("battery", data)
        )
        self.odom: Odom | None = None
        self.heard = math.nan  # monotonic time the newest odometry came
        self._since: float | None = None  # when the robot was first asked for, without any
        self._fresh = False
        self._battery: Battery | None = None
        self._charge0: float | None = None
        self._distance = 0.0
        self.malformed = 0
        self.sent = 0  # cmd_vel samples
        self._answers: list[float] = []  # odometry arrival → the cmd_vel that answered it
        self._unanswered = False

    def _enqueue(self, what: str, data: bytes) -> None:
        """On a zenoh thread: queue the sample and wake the node (nothing else)."""
        self._inbox.append((what, data, time.monotonic()))
        if what == "odom":
            self._wake()

    def _take(self) -> None:
        """Decode what came since the last look; a malformed sample is counted and dropped."""
        while self._inbox:
            what, data, heard = self._inbox.popleft()
            try:
                if what == "odom":
                    self._odometry(self.codec.decode_odom(data), heard)
                else:
                    self._battery = self.codec.decode_battery(data)
                    if self._charge0 is None and math.isfinite(self._battery.charge):
                        self._charge0 = self._battery.charge
            except ValueError:
                self.malformed += 1

    def _odometry(self, odom: Odom, heard: float) -> None:
        if self.odom is not None:
            self._distance += math.hypot(odom.x - self.odom.x, odom.y - self.odom.y)
        self.odom, self.heard, self._fresh, self._unanswered = odom, heard, True, True

    def fresh(self) -> bool:
        """Whether odometry came since the last :meth:`pose`: time for a control step."""
        self._take()
        return self._fresh

    def _mission_pose(self) -> Pose:
        """The odometry pose composed with the start pose (the odom frame's origin)."""
        assert self.robot is not None
        x0, y0, th0 = self.robot.start
        if self.odom is None:
            return self.robot.start
        c, s = math.cos(th0), math.sin(th0)
        o = self.odom
        return x0 + c * o.x - s * o.y, y0 + s * o.x + c * o.y, th0 + o.yaw

    def pose(self) -> Stamped:
        """The newest odometry in the mission frame, stamped by the robot (wall s)."""
        self._take()
        self._fresh = False
        stamp = self.odom.stamp_ns * 1e-9 if self.odom is not None else math.nan
        return Stamped(self._mission_pose(), stamp)

    def where(self) -> Pose:
        """The newest odometry pose (a real robot's best knowledge of itself)."""
        self._take()
        return self._mission_pose()

    def odometry(self) -> Odometry:
        """Speeds from the odometry's twist; distance summed over its poses; energy from charge."""
        self._take()
        v, omega = (self.odom.v, self.odom.omega) if self.odom is not None else (0.0, 0.0)
        b, energy = self._battery, 0.0
        if b is not None and self._charge0 is not None and math.isfinite(b.voltage):
            energy = max(0.0, (self._charge0 - b.charge) * b.voltage * WH)  # Ah · V → J
        return Odometry(v, omega, self._distance, energy)

    def battery(self) -> float | None:
        """The robot's own state of charge (BatteryState.percentage), once heard."""
        self._take()
        b = self._battery
        return b.percentage if b is not None and math.isfinite(b.percentage) else None

    def trouble(self) -> str | None:
        """No odometry yet, or odometry older than ``odom_timeout``: the robot is stopped."""
        self._take()
        if self.odom is None:
            return f"no odometry on {self.node.namespace}/{self.params.odom} yet"
        if time.monotonic() - self.heard > self.params.odom_timeout:  # one reason: one event
            return (
                f"odometry older than odom_timeout ({self.params.odom_timeout:g} s): "
                "stopped until it comes again"
            )
        return None

    def lost(self) -> str | None:
        """No odometry for ``lost_after``: the base is gone (off, crashed, out of reach)."""
        self._take()
        now = time.monotonic()
        if self.odom is None:  # counted from the first look (the mission's start), not setup
            self._since = now if self._since is None else self._since
        age = now - (self.heard if self.odom is not None else self._since)
        if age <= self.params.lost_after:
            return None
        what = "no odometry" if self.odom is None else "odometry stopped"
        return f"body lost: {what} for {age:.1f} s (lost_after {self.params.lost_after:g} s)"

    def command(self, v: float, omega: float) -> None:
        """Send ``cmd_vel``; zero while :meth:`trouble` says the robot cannot be driven."""
        if self.trouble() is not None:
            v = omega = 0.0
        self._cmd.put(self.codec.encode_twist(Twist2D(float(v), float(omega))))
        self.sent += 1
        if self._unanswered:
            self._answers.append(time.monotonic() - self.heard)
            self._unanswered = False

    def answers(self) -> list[float]:
        """Odometry arrival → cmd_vel sent, per sample answered since the last call."""
        out, self._answers = self._answers, []
        return out

    def close(self) -> None:
        """Zero velocity, then undeclare the node (and leave the robot's zenoh, if joined)."""
        try:
            self._cmd.put(self.codec.encode_twist(Twist2D(0.0, 0.0)))
        finally:
            self.node.close()
            if self._own is not None:
                self._own.close()
