"""A robot node served as a process: its loop on mission control's clock, rejoins, faults.

The loop takes one bus message at a time. It is written as a coroutine
(:meth:`RobotProcess.serve`) that yields whenever it would wait for the bus, so
one thread can serve many nodes (``cams host`` steps its robots in one loop); a
robot of its own waits on its bus between steps (:meth:`RobotProcess.run`). A
clock tick of the lockstep is stepped (:meth:`RobotProcess.tick`) once every
teammate message it promises has come; a tick that leaves this robot out, or
its first tick back, goes through :mod:`cams.runtime.rejoin`. Fault signals from the launcher
(:mod:`cams.runtime.robot_faults`) are obeyed between messages. If mission
control's liveliness token goes away the robot keeps its state and waits
``control_timeout`` (``--control-timeout``) for it to come back (a link outage, or
control restarted) before it ends.

On the field clock (``[mission] clock = "wall"``) the robot steps its own quanta
(:mod:`cams.runtime.field_clock`) from ``control/start`` on, taking in every
teammate message due by then and waiting for none; losing control does not stop
it, and ``control_timeout`` still bounds how long it goes on without control. A
pause, a link lost or the operator's all-stop (:mod:`cams.runtime.link`) holds it: it
stands, and its clock with it. Stopped in the lockstep it acknowledges each tick
standing. The operator's commands on tasks: :mod:`cams.runtime.robot_orders`.
A fresh process of a robot mission control knew is admitted with its last state
(``robot/<id>/admit``) and goes on from there, as in the lockstep.

However the node ends but by a kill (control/end, SIGTERM, SIGINT, an exception),
its body comes to rest first (:meth:`RobotProcess.close`).
"""

from __future__ import annotations

import logging
import signal
import time
from collections.abc import Callable, Generator
from typing import Any, NoReturn, TypeVar

import msgspec

from cams.config.mission import Mission
from cams.net.bus import Bus, BusConfig, Inbound, Keys
from cams.net.messages import Admit, Clock
from cams.net.senders import SenderCheck
from cams.planning import warm_up
from cams.runtime.field_clock import FieldClock
from cams.runtime.link import Link
from cams.runtime.loop_timing import LoopTiming
from cams.runtime.robot_faults import FaultSwitch, Killed, Switch
from cams.runtime.robot_node import RobotNode
from cams.runtime.robot_orders import RobotOrders
from cams.runtime.zones import Closed, RobotZones
from cams.team.learning import Performance

log = logging.getLogger("cams.robot")

JOIN_TIMEOUT = 120.0  # wall seconds to wait for mission control to appear (--join-timeout)
HEAR_TIMEOUT = 5.0  # wall seconds to wait for a teammate's messages promised by a tick
CONTROL_TIMEOUT = 60.0  # wall seconds mission control may be unreachable before the robot ends

T = TypeVar("T")
#: A node's coroutine: it yields the monotonic time by which to resume it (input may
#: resume it sooner) and returns its result.
Waits = Generator[float, None, T]


def team_keys(k: Keys) -> tuple[str, ...]:
    """What every robot hears; not teammates' states: activities carry what a robot needs."""
    return (k.clock(), k.control(), k.activity(), k.progress(), k.obstacles())


def exit_on_sigterm() -> None:
    """Let SIGTERM end the process as SystemExit, so that each node's body stops first."""
    signal.signal(signal.SIGTERM, _terminated)


def _terminated(signum: int, frame: Any) -> NoReturn:
    raise SystemExit(128 + signum)


class RobotProcess(RobotNode, RobotOrders, RobotZones):
    """The node of ``cams robot``: served from the bus until the mission ends."""

    switch: Switch | None = None  # fault kinds (None: not obeyed)
    join_timeout: float = JOIN_TIMEOUT  # wall seconds control's token may take to appear
    control_timeout: float = CONTROL_TIMEOUT  # wall seconds control's token may be gone
    reopen: Callable[[], Bus] | None = None  # a new session after a partition
    speed: float | None = None  # the field clock's pace (None: the mission's speed)
    _timing: LoopTiming | None = None

    def __init__(
        self, mission: Mission, robot_id: str, bus: Bus, performance: Performance | None = None
    ):
        super().__init__(mission, robot_id, bus, performance)
        self.link = Link(robot_id, mission.file.mission, self.emit)  # the field clock's holds
        self._standing = False  # held, and said so
        self.heard = 0  # control/tasks followed so far (cams.runtime.robot_orders)
        self.forfeited: set[str] = set()  # let go by the operator's order, until taken over
        self.retired: str | None = None  # decommissioned: REASSIGN or FINISH (robot_orders)
        self.closed: dict[str, Closed] = {}  # zones closed at run time (cams.runtime.zones)
        self.limits: dict[str, Any] = {}  # speed limits set at run time (cams.runtime.zones)
        self.held_by: str | None = None  # the closed zone it stood in (held until released)
        self._closed = False

    @property
    def timing(self) -> LoopTiming:
        """The field clock's deadlines kept (``loop_timing`` events)."""
        if self._timing is None:
            self._timing = LoopTiming()
        return self._timing

    def _declare(self) -> None:
        """Subscribe to what a robot hears and hold its liveliness token."""
        b, k = self.bus, self.keys
        for key in team_keys(k):
            b.subscribe(key)
        b.subscribe(k.admit(self._id))
        b.watch_liveliness(k.alive())
        b.token(k.alive(self._id))
        rid = self._id
        for key in (k.state(rid), k.activity(rid), k.event(rid), k.plan(rid), k.obstacles(rid)):
            b.declare(key)
        for task in self.tasks:
            b.declare(k.progress(rid, task))

    def run(self) -> str:
        """Serve ticks on this thread until mission control ends the mission; why it ended."""
        serving = self.serve()
        try:
            while True:
                self.bus.wait(max(next(serving) - time.monotonic(), 0.0))
        except StopIteration as end:
            return end.value

    def serve(self) -> Waits[str]:
        """The node's loop as a coroutine (see :data:`Waits`); returns why it ended."""
        warm_up()  # before joining: covered by the join timeout, not a tick's
        self.estimates.prepare()  # so are the team's first task-time estimates
        self._declare()
        joined = time.monotonic()
        log.info("on the bus; waiting up to %g s for mission control", self.join_timeout)
        if self.wall:
            return (yield from self._serve_wall(joined))
        while self.ended is None:
            yield from self._obey_faults()
            got = yield from self._receive(1.0)
            if (gone := self._gone()) is not None:
                return gone
            if got is None:
                if not self.control_seen and time.monotonic() - joined > self.join_timeout:
                    return f"no mission control within {self.join_timeout:g} s"
                continue
            if not isinstance(got.message, Clock):
                self.handle(got)
            elif self.lockstep.repeats(got.message) and self.sense.nonsense(got) is None:
                self.answer_again(got.message)
            elif self.sensible(got):
                yield from self._on_clock(got.message)
        return self.ended

    def answer_again(self, clock: Clock) -> None:
        """Answer a tick already stepped, sent by a restarted control, with the last ack.

        Control killed before it recorded this robot's acknowledgement carries on from
        an earlier tick (:mod:`cams.runtime.rejoin`): the robot steps nothing twice,
        and says again where it is.
        """
        if not self.lockstep.member(clock):
            self.say_rejoining()
        elif self._ack is not None:
            log.warning(
                "tick %d, already stepped, from a restarted control: acknowledged with tick %d",
                clock.tick,
                self._ack.tick,
            )
            self._put(self.keys.state(self._id), self._ack)

    def _receive(self, timeout: float, odometry: bool = False) -> Waits[Inbound | None]:
        """The next valid bus message, or None when none came within ``timeout`` wall s.

        With ``odometry``, None as soon as a real body's driver has a fresh reading.
        """
        deadline = time.monotonic() + timeout
        while (got := self.bus.poll(0.0)) is None:
            if time.monotonic() >= deadline or (odometry and self.driver.fresh()):
                return None
            yield deadline
        return got

    def _gone(self) -> str | None:
        """Why to end: mission control unreachable for longer than ``control_timeout``."""
        if self.control_lost is not None and time.monotonic() > (
            self.control_lost + self.control_timeout
        ):
            return f"mission control is gone (unreachable for {self.control_timeout:g} s)"
        return None

    def _serve_wall(self, joined: float) -> Waits[str]:
        """The field clock: from control/start (or an admission), a quantum every tick/speed s.

        Held (paused, or its link lost) the robot steps none: it stands (:meth:`_held`).
        """
        field: FieldClock | None = None
        while self.ended is None:
            yield from self._obey_faults()
            if (gone := self._gone()) is not None:
                return gone
            if field is None:
                field = self._field_clock()
            driving = field is not None and not self._held(field)
            if field is not None and driving and field.wait() <= 0:
                clock = field.next()
                for inbound in self.inbox.due(clock):
                    self._take_in(inbound)
                self.tick(clock)
                self.lockstep.stepped(clock)
                self.timing.record(field.late(), self.driver.answers())
                if (timing := self.timing.report(clock.t)) is not None:
                    self.emit("loop_timing", **timing)
                continue
            if field is not None and driving and self.driver.fresh():  # a real body's odometry
                self.track(field.now())
                continue
            wait = 1.0 if field is None else min(max(field.wait(), 0.0), self.link.every)
            got = yield from self._receive(wait, odometry=driving)
            if got is None:
                if field is None and time.monotonic() - joined > self.join_timeout:
                    return f"no mission control start within {self.join_timeout:g} s"
            elif not isinstance(got.message, Clock):  # the field clock is the robot's own
                self.handle(got)
        return self.ended

    def _field_clock(self) -> FieldClock | None:
        """The field clock once the mission is under way for this robot, else None.

        A fresh process admitted by mission control (a restart) takes up its last
        known state and goes on from that state's quantum. Otherwise the clock starts
        at 0 on control/start once a beat at t = 0 came: a start that zenoh's cache
        hands a process joining later comes with beats of a mission under way.
        """
        info = self._mission.file.mission
        admit = self.lockstep.admit
        if admit is None and not (self.started and self.link.begun):
            return None
        field = FieldClock(info.tick, self.speed or info.speed, admit.tick - 1 if admit else 0)
        every = info.tick / field.speed
        if admit is not None:
            self._take_up(admit, fresh=True)
            at = round(field.k * info.tick, 9)
            log.info("admitted: going on from t=%g s, stepping every %g wall s", at, every)
        else:
            log.info("control/start heard: stepping every %g wall s", every)
        self.link.watch()
        return field

    def _held(self, field: FieldClock) -> bool:
        """Whether the robot is held (:mod:`cams.runtime.link`); held, it stands.

        Zero velocity at once and again every tick period, each time with a state of
        where it stands; the clock stands with it (re-based: no burst of quanta after).
        """
        if not self.link.holds(quiet=not self.bus.pending()):
            self._standing = False
            return False
        if not self._standing or field.wait() <= 0:
            self._standing = True
            field.stand()
            self._halt()
            self._say_standing()
        return True

    def handle(self, inbound: Inbound) -> None:
        """Take in one bus message; the link (:mod:`cams.runtime.link`) and orders first."""
        self.link.hear(inbound)
        self.obey(inbound)  # cancel, and what control accepted (cams.runtime.robot_orders)
        super().handle(inbound)

    def tick(self, clock: Clock) -> None:
        """Step one quantum; stopped by the operator, stand through it and acknowledge it.

        Stopped, the behaviour is not stepped and ALLIANCE not updated: the robot keeps
        its claim and broadcasts as usual (:mod:`cams.runtime.link`).
        """
        if not self.link.stopped:
            super().tick(clock)
            return
        self._time = clock.t - clock.dt
        self._halt()
        if self.driver.steppable:
            self.driver.hold(clock.dt)  # braked through the quantum
        self._time = clock.t
        self._publish(clock)

    def _halt(self) -> None:
        """Zero velocity now, braked where it stands (a steppable body's time stands still)."""
        self.drive(0.0, 0.0)
        self.driver.hold(0.0)

    def _say_standing(self) -> None:
        """Publish the events queued, and the last state again as the body stands now."""
        for ev in self._events:
            self._put(self.keys.event(self._id), ev)
        self._events.clear()
        if self._ack is None:
            return
        x, y, th = self.driver.where()
        o, c = self.driver.odometry(), self.bus.counters
        state = msgspec.structs.replace(
            self._ack,
            pose=[float(x), float(y), float(th)],
            v=float(o.v),
            omega=float(o.omega),
            wheels=list(self._wheels),
            distance=float(o.distance),
            energy=float(o.energy),
            clearance=self.clearance(x, y),
            sent=c.sent + 1,
            received=c.received,
            dropped=c.dropped_malformed,
            refused=c.dropped_unauthorized,
        )
        self._put(self.keys.state(self._id), state)

    def close(self, goodbye: bool = True) -> None:
        """Leave the bus; with ``goodbye``, the body at rest first (:meth:`Driver.close`).

        Ended other than by mission control (a signal, an exception) the robot also
        says where it stands, wheels at zero. A kill fault stands for SIGKILL: no
        goodbye.
        """
        if self._closed:
            return
        self._closed = True
        try:
            self.lifecycle.shutdown()  # the active behaviour told why it stops
            if goodbye:
                try:
                    self._halt()
                    if self.ended is None:
                        self._say_standing()
                finally:
                    self.driver.close()
        finally:
            self.bus.close()

    def _on_clock(self, clock: Clock) -> Waits[None]:
        """Step a tick of the lockstep; outside it, ask to be taken back."""
        if not self.lockstep.member(clock):
            self.say_rejoining()
            return
        gone, back = self.lockstep.changes(clock)
        for robot in gone:
            self.alliance.lost(robot, clock.t - clock.dt)
        self.inbox.welcome(clock, back)
        if self.lockstep.returning(clock):
            if not (yield from self._rejoin(clock)):
                return
        else:
            yield from self._hear_all(clock)
        self.tick(clock)
        self.lockstep.stepped(clock)

    def _rejoin(self, clock: Clock) -> Waits[bool]:
        """Wait for this tick's admission and resume from it; False if none came."""
        deadline = time.monotonic() + HEAR_TIMEOUT
        while (admit := self.lockstep.admission(clock)) is None and self.ended is None:
            got = yield from self._receive(deadline - time.monotonic())
            if got is None:
                log.warning("tick %d: no admission from mission control", clock.tick)
                self.say_rejoining(force=True)
                return False
            if not isinstance(got.message, Clock):
                self.handle(got)
        if admit is None:
            return False
        self._take_up(admit, fresh=self.lockstep.last_tick == 0)
        self.inbox.welcome(clock, list(clock.sent))
        for inbound in self.inbox.due(clock):
            self._take_in(inbound)
        return True

    def _take_up(self, admit: Admit, fresh: bool) -> None:
        """Take the ledger's task progress and, in a ``fresh`` process, the last known state."""
        for tid, p in admit.progress.items():
            if tid in self.tasks:
                self.alliance.record_progress(tid, p)
                if p >= 1.0:
                    self.done.add(tid)
        s = admit.state
        if s is not None and fresh:  # a restart: the body where it was, counters as they were
            self.driver.resume(tuple(s.pose), s.distance, s.energy, s.t)  # type: ignore[arg-type]
            if self.battery is not None:
                self.battery.resume(s)  # its charge as it was, from the energy drawn by then
            self.replans, self.takeovers, self.team_sent = s.replans, s.takeovers, s.team_sent
            self._time, self._ack = s.t, s
            self.emit("resumed", tick=s.tick, pose=s.pose, distance=s.distance, energy=s.energy)

    def _obey_faults(self) -> Waits[None]:
        """Carry out faults: mute toggles, freeze and partition block until they end.

        Only a robot of a shared host is told ``kill`` (it raises :class:`Killed`) or
        ``hang`` (a freeze: its process, and zenoh, go on for the others).
        """
        while self.switch is not None and (kind := self.switch.take()) is not None:
            log.warning("fault %s", kind)
            if kind == "kill":
                raise Killed
            if kind == "mute":
                self.muted = not self.muted
            elif kind in ("freeze", "hang"):
                yield from self.switch.hold(kind)
            elif kind == "partition" and self.reopen is not None:
                self.bus.close()
                yield from self.switch.hold(kind)
                self.bus = self.reopen()
                self._declare()

    def _hear_all(self, clock: Clock) -> Waits[None]:
        """Take in every teammate message sent before this tick, all that the tick promises.

        Wait (up to HEAR_TIMEOUT) until the inbox holds every message ``clock.sent``
        promises, then take them in in the inbox's fixed order.
        """
        deadline = time.monotonic() + HEAR_TIMEOUT
        while (late := self.inbox.missing(clock)) and self.ended is None:
            got = yield from self._receive(deadline - time.monotonic())
            if got is None:
                log.warning(
                    "tick %d: messages from %s still missing after %g s; going on",
                    clock.tick,
                    ", ".join(late),
                    HEAR_TIMEOUT,
                )
                break
            if isinstance(got.message, Clock):  # cannot come before our acknowledgement
                if self.sensible(got):
                    log.warning("tick %d came while tick %d waits", got.message.tick, clock.tick)
                continue
            self.handle(got)
        for inbound in self.inbox.due(clock):
            self._take_in(inbound)


def main(
    mission: Mission,
    robot_id: str,
    config: BusConfig,
    performance: Performance | None = None,
    control_timeout: float = CONTROL_TIMEOUT,
    speed: float | None = None,
) -> bool:
    """``cams robot``: run one node until the mission ends; whether it ended succeeded."""
    switch = FaultSwitch().install()
    exit_on_sigterm()

    def open_bus() -> Bus:
        with switch.shielded():  # zenoh's threads never take a fault signal
            return Bus(Keys(mission.id), config, SenderCheck(r.id for r in mission.robots))

    node = RobotProcess(mission, robot_id, open_bus(), performance)
    node.switch, node.reopen = switch, open_bus
    node.join_timeout = config.connect_timeout or JOIN_TIMEOUT
    node.control_timeout, node.speed = control_timeout, speed
    try:
        reason = node.run()
    finally:
        node.close()
    print(f"cams robot {robot_id}: {reason}", flush=True)
    return reason.startswith("control/end: succeeded")  # a failed mission: exit 1
