"""``cams ros2-sim``: a mission robot's simulated body served as a ROS 2 base over rmw_zenoh.

So that the ros2 driver, or any ROS 2 tool on rmw_zenoh, can be tried without a
robot and without ROS: the body a ``cams robot`` would drive (same model, start,
terrain and seed) takes ``geometry_msgs/Twist`` on ``cmd_vel`` and publishes
``nav_msgs/Odometry`` and ``sensor_msgs/BatteryState``, on wall time, with the
wire format of :mod:`cams.net.ros2`. Like a real base controller it halts on its
own when commands stop coming, and it drops what an rmw_zenoh subscriber drops
(a sample without the attachment), counting it.

Zenoh callbacks only enqueue; one loop drains the queue and steps the body.
"""

from __future__ import annotations

import collections
import contextlib
import logging
import math
import queue
import signal
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import zenoh

from cams.config.chargers import slot_points, slot_spacing
from cams.config.mission import Mission
from cams.net.bus import BusConfig, BusRefused
from cams.net.ros2 import (
    BATTERY_STATE,
    ODOMETRY,
    TWIST,
    Battery,
    Codec,
    Odom,
    Ros2Node,
    Twist2D,
    qualify,
    robot_namespace,
    type_hash,
)
from cams.world.battery import Charge
from cams.world.kinematics import wheel_speeds
from cams.world.sim import Body
from cams.world.site import Incline, site_maps
from cams.world.terrain import CellLookup

log = logging.getLogger("cams.ros2_sim")

BATTERY_RATE = 1.0  # Hz, as ROS 2 battery drivers commonly publish
VOLTS = 24.0  # the nominal pack voltage: BatteryState's charge and capacity are in Ah
WH = 3600.0  # J per watt-hour
HALT = Twist2D(0.0, 0.0)


@dataclass(frozen=True)
class SimConfig:
    """What ``cams ros2-sim`` serves besides the mission: names, rates, imperfections.

    Raises:
        ValueError: a bad ROS name or distro, or a number out of range.
    """

    robot: str
    namespace: str
    node: str = "base"
    domain: int = 0
    distro: str = "jazzy"
    cmd_vel: str = "cmd_vel"
    odom: str = "odom"
    battery: str = "battery_state"
    rate: float = 100.0  # Hz: body integration
    odom_rate: float = 50.0  # Hz
    odom_latency: float = 0.0  # s from measurement to publication (the stamp stays)
    odom_noise: float = 0.0  # m: std of Gaussian position noise on odometry
    battery_wh: float = 500.0
    cmd_timeout: float = 0.5  # s without cmd_vel before the base halts

    def __post_init__(self) -> None:
        type_hash(TWIST, self.distro)  # a known distro
        for topic in (self.cmd_vel, self.odom, self.battery):
            qualify(topic, self.namespace)
        positive = ("rate", "odom_rate", "battery_wh", "cmd_timeout")
        for name in (*positive, "odom_latency", "odom_noise"):
            value = getattr(self, name)
            if not math.isfinite(value) or value < 0 or (value == 0 and name in positive):
                least = "> 0" if name in positive else ">= 0"
                raise ValueError(f"--{name.replace('_', '-')}: expected a number {least}")
        if self.domain < 0:
            raise ValueError("--domain: expected a ROS domain id >= 0")


class SimBase:
    """The simulated body behind the ROS 2 interface, with no zenoh: what the loop steps.

    Times are ``time.monotonic()`` seconds; stamps are ``time.time_ns()``.
    """

    def __init__(self, mission: Mission, config: SimConfig, now: float):
        spec, self.model = mission.robot(config.robot), mission.model_of(config.robot)
        index = [r.id for r in mission.robots].index(spec.id)
        seed = mission.file.mission.seed
        x0, y0, theta0 = (float(c) for c in spec.start)
        self.config, self.start = config, (x0, y0, theta0)
        self.body = Body(self.model, self.start, seed=seed * 1009 + index)  # as cams robot's
        maps = site_maps(mission, self.model, include_hidden=True)
        self.roughness, self.cells = maps.roughness, CellLookup(maps.terrain)
        self.slope = Incline(maps.terrain)
        self.charge, self.docks = _battery(mission, config.robot)  # a [battery]: the model's
        self.drawn = 0.0  # J the body had drawn when the charge was last updated
        self.noise = np.random.default_rng([seed, index, 1])
        self.codec = Codec(config.distro)
        self.command, self.commanded, self.t = HALT, -math.inf, now
        self.taken = self.unattached = self.malformed = 0

    def take(self, payload: bytes, stamp: int | None, received: float) -> None:
        """One cmd_vel sample: the latest command, unless an rmw_zenoh subscriber drops it."""
        if stamp is None:
            self.unattached += 1
            if self.unattached == 1:
                log.warning("dropped a cmd_vel without the rmw_zenoh attachment (counted)")
            return
        try:
            self.command = self.codec.decode_twist(payload)
        except ValueError as exc:
            self.malformed += 1
            if self.malformed == 1:
                log.warning("dropped a malformed cmd_vel (counted): %s", exc)
            return
        self.commanded, self.taken = received, self.taken + 1

    def advance(self, now: float) -> None:
        """Integrate the body to ``now`` with the latest command, clipped to the model's limits.

        Halted (wheels braked) once the command is older than ``cmd_timeout``.
        """
        dt, self.t = now - self.t, max(self.t, now)
        if dt <= 0.0:
            return
        if now - self.commanded > self.config.cmd_timeout:
            self.command = HALT
        if self.command == HALT:
            self.body.hold(dt)
            self._recharge(dt)
            return
        lim = self.model.limits
        v = min(max(self.command.v, -lim.v_max), lim.v_max)
        omega = min(max(self.command.omega, -lim.omega_max), lim.omega_max)
        x, y, _ = self.body.pose
        phi = float(self.roughness[self.cells.cell(x, y)])
        slope = self.slope(x, y, self.body.pose[2])
        self.body.step(*wheel_speeds(v, omega, self.model), dt, roughness=phi, slope=slope)
        self._recharge(0.0)

    def _recharge(self, dt: float) -> None:
        """A [battery]'s charge: what the body drew taken out, a dock's power put in at rest.

        A base standing (halted) within its footprint of a charger slot is docked.
        """
        if self.charge is None:
            return
        self.charge.draw(self.body.energy - self.drawn)
        self.drawn = self.body.energy
        x, y, _ = self.body.pose
        reach = self.model.geometry.footprint_radius
        if dt > 0.0 and any(math.dist((x, y), p) <= reach for p in self.docks):
            self.charge.put(dt)

    def odometry(self, stamp_ns: int) -> Odom:
        """The pose relative to the start pose (the odom frame), velocity in the body frame."""
        x, y, theta = self.body.pose
        if self.config.odom_noise > 0.0:
            nx, ny = self.config.odom_noise * self.noise.standard_normal(2)
            x, y = x + float(nx), y + float(ny)
        x0, y0, theta0 = self.start
        c, s = math.cos(theta0), math.sin(theta0)
        dx, dy = x - x0, y - y0
        yaw = math.remainder(theta - theta0, math.tau)
        return Odom(
            stamp_ns,
            "odom",
            "base_link",
            c * dx + s * dy,
            c * dy - s * dx,
            yaw,
            self.body.v,
            self.body.omega,
        )

    def battery(self, stamp_ns: int) -> Battery:
        """The state of charge: the robot's [battery], else the energy drawn of ``battery_wh``."""
        if self.charge is not None:
            wh = self.charge.capacity / WH
            left = self.charge.level
        else:
            wh = self.config.battery_wh
            left = max(0.0, 1.0 - self.body.energy / (wh * WH))
        capacity = wh / VOLTS
        return Battery(stamp_ns, VOLTS, left, capacity * left, capacity, True)


def _battery(mission: Mission, robot: str) -> tuple[Charge | None, list[tuple[float, float]]]:
    """The robot's charge at the start and the mission's charger slots (none without a battery)."""
    battery = mission.model_of(robot).battery
    if battery is None:
        return None, []
    start = mission.robot(robot).charge
    models = [m for m in (mission.model_of(r.id) for r in mission.robots) if m.battery]
    spacing = slot_spacing(
        [m.geometry.footprint_radius for m in models], [m.safety.separation for m in models]
    )
    docks = [p for c in mission.file.chargers for p in slot_points(c, spacing)]
    return Charge(battery, 1.0 if start is None else start), docks


def serve(mission: Mission, config: SimConfig, bus: BusConfig) -> None:
    """Serve the robot until SIGINT or SIGTERM, then halt it and close.

    Raises:
        BusRefused: zenoh would not open (an endpoint in use, nobody at a connect one).
    """
    stop = threading.Event()

    def on_signal(signum: int, frame: Any) -> None:
        stop.set()

    old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        sim = SimBase(mission, config, time.monotonic())
        try:
            session = zenoh.open(bus.to_zenoh())
        except zenoh.ZError as exc:
            raise BusRefused(bus, exc) from None
        try:
            _serve(sim, session, bus, stop)
        finally:
            with contextlib.suppress(zenoh.ZError):
                session.close()  # type: ignore[no-untyped-call]
    finally:
        for s, handler in old.items():
            signal.signal(s, handler)


def _serve(sim: SimBase, session: zenoh.Session, bus: BusConfig, stop: threading.Event) -> None:
    c = sim.config
    node = Ros2Node(session, name=c.node, namespace=c.namespace, domain=c.domain, distro=c.distro)
    inbox: queue.SimpleQueue[tuple[bytes, int | None, float]] = queue.SimpleQueue()
    put, clock = inbox.put, time.monotonic
    cmd = node.subscriber(c.cmd_vel, TWIST, lambda data, stamp: put((data, stamp, clock())))
    odom, battery = node.publisher(c.odom, ODOMETRY), node.publisher(c.battery, BATTERY_STATE)
    log.info("cmd_vel on %s; odom on %s; battery on %s", cmd.key, odom.key, battery.key)
    print(
        f"cams ros2-sim {c.robot}: serving {node.namespace} on {', '.join(bus.endpoints())}",
        flush=True,
    )
    delayed: collections.deque[tuple[float, Odom]] = collections.deque()
    step, next_odom, next_battery = 1.0 / c.rate, clock(), clock()
    next_step = clock()
    try:
        while not stop.is_set():
            with contextlib.suppress(queue.Empty):  # every command that came, then step
                sim.take(*inbox.get(timeout=max(0.0, next_step - clock())))
                while True:
                    sim.take(*inbox.get_nowait())
            now = clock()
            if now < next_step:
                continue
            next_step = max(next_step + step, now)  # no catching up after a stall
            sim.advance(now)
            if now >= next_odom:
                next_odom = max(next_odom + 1.0 / c.odom_rate, now)
                delayed.append((now + c.odom_latency, sim.odometry(time.time_ns())))
            while delayed and delayed[0][0] <= now:
                odom.put(sim.codec.encode_odom(delayed.popleft()[1]))
            if now >= next_battery:
                next_battery = max(next_battery + 1.0 / BATTERY_RATE, now)
                battery.put(sim.codec.encode_battery(sim.battery(time.time_ns())))
        sim.command = HALT  # the last word: standing still
        sim.advance(clock())
        odom.put(sim.codec.encode_odom(sim.odometry(time.time_ns())))
        log.info(
            "stopped: %d cmd_vel taken, dropped %d without attachment and %d malformed",
            sim.taken,
            sim.unattached,
            sim.malformed,
        )
    finally:
        node.close()


def ros2_sim_args(mission: Mission, bus: Sequence[str]) -> dict[str, list[str]]:
    """``cams ros2-sim`` process name → arguments, one per robot on the ``ros2`` driver.

    A sim joins the CAMS bus, or listens on the robot's own ``connect`` endpoint.
    """
    sims = {}
    for robot in mission.robots:
        if robot.driver.name != "ros2":
            continue
        p = robot.driver.params
        where = (
            ["--listen", p.connect] if p.connect else [a for ep in bus for a in ("--connect", ep)]
        )
        sims[f"ros2-sim.{robot.id}"] = [
            "ros2-sim",
            "--mission",
            str(mission.path),
            "--id",
            robot.id,
            *where,
            *("--namespace", p.namespace or robot_namespace(robot.id)),
            *("--domain", str(p.domain), "--distro", p.distro),
            *("--cmd-vel", p.cmd_vel, "--odom", p.odom, "--battery", p.battery_state),
        ]
    return sims
