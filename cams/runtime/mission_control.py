"""Mission control: the simulated clock in lockstep, the task ledger, the end and the summary.

Control publishes ``clock`` ticks of ``mission.tick`` simulated seconds to the
robots in the lockstep (``Clock.sent`` names them). After each tick it waits
until every one has acknowledged it (its ``state``); one that has not within
``ack_timeout`` wall seconds is declared failed (a ``robot_failed`` event) and
leaves the lockstep, so the team goes on at full pace. Liveliness
(``alive/<id>``) removes a dead robot at once. A robot that comes back (its
token reappears, or it says ``rejoining``) is re-admitted at the next tick with
its last known state (``robot/<id>/admit``). With a finite ``speed`` a tick is
not published before its wall-clock time, ``t / speed``.
Control also waits for every team message an acknowledgement counts (zenoh keeps
order per key only: a robot's last progress may come after its state), so the
tick a mission ends at never depends on arrival order.

Control alone sees every true pose, so it senses contact (:mod:`cams.runtime.contact`)
after each tick's acknowledgements (field clock: at most once a tick): two bodies that
came to overlap get a ``collision`` event each and are stopped (``control/contact``,
``reason`` the two ids), unless ``CAMS_TRAFFIC=ghost`` (:mod:`cams.config.traffic`).

Everything on the bus is recorded (:mod:`cams.net.record`). Progress messages keep
the task ledger, and so does the operator's ``control/cancel``; the mission succeeds when
every task is done or canceled (fails when one failed for a cancel: its dependents), times
out at the time limit, and fails on abort, when tasks are stranded
(:mod:`cams.runtime.stranded`), or when no robot came back within
``rejoin_grace`` wall seconds of the last one leaving.

On the field clock (``[mission] clock = "wall"``) the robots keep their own time
(:mod:`cams.runtime.field_clock`): control publishes no clock and waits for no
acknowledgement. Its time is the newest robot state's; it records, keeps the
ledger (catching up from the finishes each activity reports after a restart),
ends the mission by the same rules and writes the summary; it beats, which says
whether the team is paused, and admits robots that come back
(:mod:`cams.runtime.field_control`).
"""

from __future__ import annotations

import logging
import math
import os
import queue
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from cams.config.mission import Mission
from cams.config.traffic import GHOST, traffic_mode
from cams.net.bus import CONTROL_ID, Bus, BusConfig, Keys
from cams.net.messages import Admit, Clock, Control, Event
from cams.net.record import Recorder, write_summary
from cams.net.senders import SenderCheck
from cams.runtime.contact import Contacts
from cams.runtime.field_control import FieldControl
from cams.runtime.inbox import Numbering
from cams.runtime.ledger import RobotEntry, TaskLedger
from cams.runtime.orders import ANSWERED, OPEN, Orders
from cams.runtime.resume import rebuild
from cams.runtime.sanity import Sense
from cams.runtime.stranded import stranded
from cams.runtime.waits import Waits

log = logging.getLogger("cams.control")

SUCCEEDED, FAILED, TIMEOUT = "succeeded", "failed", "timeout"
TEAM = ("activity", "progress", "obstacles")  # the messages State.team_sent counts
REJOIN_GRACE = 30.0  # wall seconds to wait for a robot to come back when none is left
VIEW_PERIOD = 0.1  # wall seconds between views for watchers (the console draws at 10 Hz)
REJOINING = "rejoining"  # the event a robot outside the lockstep sends to be re-admitted
INTERRUPTED = "interrupted (Ctrl-C)"  # the reason of a run ended by SIGINT


class MissionControl(FieldControl, Orders, Waits):
    """Runs one mission's clock over a bus and records it to ``run_dir``."""

    def __init__(
        self,
        mission: Mission,
        bus: Bus,
        run_dir: Path,
        *,
        speed: float | None = None,
        ack_timeout: float = 10.0,
        join_timeout: float = 60.0,
        rejoin_grace: float = REJOIN_GRACE,
        wait_for: Sequence[str] = (),
        processes: dict[str, Any] | None = None,  # the launcher's layout, for meta.json
    ):
        self.mission = mission
        self.bus = bus
        self.keys = bus.keys
        self.run_dir = Path(run_dir)
        self.speed = mission.file.mission.speed if speed is None else speed
        self.ack_timeout = ack_timeout
        self.join_timeout = join_timeout
        self.rejoin_grace = rejoin_grace
        # others whose alive token the clock waits for, besides the robots (the launcher's
        # session when it strikes faults or draws views: it must see the first tick)
        self.wait_for = {i: False for i in wait_for}
        self._admit: set[str] = set()  # robots to take back into the lockstep at the next tick
        self.ledger = TaskLedger(mission)
        self.sense = Sense(mission)
        self.robots = {r.id: RobotEntry(r.id) for r in mission.robots}
        self.heard = Numbering()  # which of each robot's team messages have come
        meta: dict[str, Any] = {"mission": mission.id, "mission_file": str(mission.path)}
        meta["endpoints"] = bus.config.endpoints()  # where an operator joins (cams release)
        meta |= {"processes": processes} if processes else {}
        self.recorder = Recorder(self.run_dir, meta)
        self.t = 0.0
        self.tick = 0
        self.going = False  # said start (or resume): robots that come back are admitted
        self.paused = False
        self.aborted: str | None = None
        self.finished: str | None = None  # an open mission ended by the operator (why)
        self.told: list[Control] = []  # what control told the robots (cams.runtime.orders)
        self.answered: set[str] = set()  # refs of the operator's commands answered
        self.zones: dict[str, Any] = {}  # zones the operator closed (cams.runtime.orders)
        self.resumed = False  # rebuilt from the run directory's recording (cams.runtime.resume)
        self.over = False  # control/end said: robots now leave
        self.replayed: set[int] = set()  # hashes of (key, payload) of the recording resumed
        self._view_due = 0.0  # wall time (monotonic) the next view is due
        self.wall = mission.file.mission.clock == "wall"  # the field clock: robots keep time
        self.traffic = traffic_mode()  # CAMS_TRAFFIC: a bad value fails here, at start-up
        self.contacts = Contacts(
            {r.id: mission.model_of(r.id).geometry.footprint_radius for r in mission.robots}
        )
        self._touched = -math.inf  # simulated time contacts were last looked for (field clock)
        self._beats = self.keys.control("beat")

    # -- inbound -----------------------------------------------------------------------
    def _take(self, timeout: float) -> bool:
        """Record and handle the next sample, waiting up to ``timeout``; False if none came."""
        if (now := time.monotonic()) >= self._view_due:
            self._view_due = now + VIEW_PERIOD
            self.bus.show(self.keys.view(), self.view())
        try:
            item = self.bus.raw(timeout)
        except queue.Empty:
            return False
        self.receive(item)
        return True

    def receive(self, item: tuple[str, bytes | None, float, bool | None]) -> None:
        """Record one sample, then act on it if it decodes and makes sense (else count it)."""
        key, payload, received, alive = item
        if self.replayed and payload is not None and hash((key, payload)) in self.replayed:
            return  # recorded before a restart: zenoh-ext recovery hands a new subscriber caches
        if key == self._beats:
            return  # its own heartbeat (the field clock): nothing the record needs
        self.recorder.write(received, key, payload, alive)
        inbound = self.bus.decode(item)
        if inbound is None:
            return
        why = self.sense.nonsense(inbound)
        if why is None:
            self.handle(inbound)
        else:
            self.bus.drop(key, why)
            if inbound.kind == "control" and inbound.ident in ANSWERED:  # e.g. an unknown task
                self.answer(inbound, f"control/{inbound.ident}: {why}")

    def _pump(self, duration: float) -> None:
        """Handle messages for ``duration`` wall seconds, then everything still queued."""
        deadline = time.monotonic() + duration
        while (left := deadline - time.monotonic()) > 0:
            self._take(left)
        while self._take(0.0):
            pass
        self.recorder.flush()

    def handle(self, inbound: Any) -> None:
        """Act on one decoded, sensible message (a live one, or one replayed on resume)."""
        msg = inbound.message
        if inbound.kind == "alive":
            robot = self.robots.get(inbound.ident or "")
            if inbound.ident in self.wait_for and inbound.alive:
                self.wait_for[inbound.ident] = True
            if robot is not None:
                robot.alive = bool(inbound.alive)
                if self.wall and robot.alive and robot.joined:  # no lockstep to admit it to
                    robot.member, robot.lost_at = True, None
                if robot.alive and robot.joined and (self.tick > 0 or self.wall and self.going):
                    self._admit.add(robot.id)  # restarted, or its link healed
                robot.joined = robot.joined or robot.alive
                if not robot.alive:
                    if self.over:  # at the end robots leave as told: that is no loss
                        log.info("robot %s left at t=%.2f s", robot.id, self.t)
                    else:
                        log.warning("robot %s lost at t=%.2f s", robot.id, self.t)
                    self._leave(robot)
        elif inbound.kind == "state" and msg.robot in self.robots:
            self.robots[msg.robot].update(msg)
            self.ledger.held(msg)
            if self.wall:
                self.t = max(self.t, msg.t)
                self._admit.discard(msg.robot)  # stepping: it took its admission, or needs none
        elif inbound.kind in TEAM:
            if msg.robot in self.robots:
                self.heard.come(msg.robot, msg.n)
            if inbound.kind in ("activity", "progress"):
                why = self.ledger.take(msg)
                if why:
                    self.bus.refuse(inbound.key, why)
        elif inbound.kind == "event":
            robot = self.robots.get(msg.robot)
            if robot is not None:
                robot.heard(msg)  # an all-stop, or its release
            if msg.event == REJOINING and robot is not None and robot.alive and self.tick > 0:
                detail = msg.detail or {}
                if robot.member and detail.get("tick") == 0 and robot.acked > 0:
                    self._leave(robot)  # a new process that stepped no tick: wait for no ack
                if isinstance(sent := detail.get("team_sent"), int):  # what it sent by now:
                    # what has not come was sent while control could not hear (restarted)
                    self.heard.rise(robot.id, max(self.heard.floor(robot.id), sent))
                self._admit.add(robot.id)
            log.info(
                "t=%.2f %s: %s %s %s", msg.t, msg.robot, msg.event, msg.task or "", msg.detail or ""
            )
        elif inbound.kind == "control" and msg.sender != CONTROL_ID:
            self._obey(inbound)  # pause, resume, abort, cancel (cams.runtime.orders)

    def _live(self) -> list[RobotEntry]:
        """The robots in the lockstep."""
        return [r for r in self.robots.values() if r.member]

    def _leave(self, robot: RobotEntry) -> None:
        """Take a robot out of the lockstep (lost or failed) as of now."""
        self._admit.discard(robot.id)
        self.ledger.holders.let_go(robot.id, self.t)  # its tasks are free for a takeover
        if robot.member:
            robot.member, robot.lost_at = False, self.t

    def _fail(self, robot: RobotEntry, reason: str) -> None:
        """Declare a robot failed: it leaves the lockstep and the log says why."""
        log.warning("robot %s failed at t=%.2f s: %s", robot.id, self.t, reason)
        self._leave(robot)
        event = Event(
            robot=robot.id, t=self.t, event="robot_failed", task=None, detail={"reason": reason}
        )
        self.bus.put(self.keys.event(robot.id), event)

    def touch(self, replay: bool = False) -> None:
        """Look for contacts among the newest states: a ``collision`` event each, and a stop.

        ``replay`` (a resume): the robots alive, quietly: the recording holds the events.
        """
        robots = [r for r in self.robots.values() if r.alive] if replay else self._live()
        for c in self.contacts.update([r.last for r in robots if r.last], count=not replay):
            if not replay:
                log.warning("t=%.2f contact: %s", c.t, c)
                for event in c.events():
                    self.bus.put(self.keys.event(event.robot), event)
                if self.traffic != GHOST:  # ghosts pass through each other
                    self._say("contact", f"{c.a} {c.b}")

    def _readmit(self) -> None:
        """Take back every robot that returned, as of the next tick."""
        tick = self.tick + 1
        for rid in sorted(self._admit):
            robot = self.robots[rid]
            if robot.member or not robot.alive:
                continue
            admit = self._admission(rid, tick)
            self.bus.put(self.keys.admit(rid), admit)
            robot.member, robot.lost_at, robot.acked = True, None, self.tick
            log.warning("robot %s re-admitted at tick %d (t=%.2f s)", rid, tick, admit.t)
        self._admit.clear()

    def _admission(self, rid: str, tick: int) -> Admit:
        """A robot's admission from ``tick`` on: its newest state, the ledger's progress."""
        return Admit(
            robot=rid,
            tick=tick,
            t=round(tick * self.mission.file.mission.tick, 9),
            state=self.robots[rid].last,
            progress={tid: e.progress for tid, e in self.ledger.tasks.items()},
            told=list(self.told),
        )

    def _late(self) -> list[str]:
        """Live robots that have not acknowledged the current tick, or not all it said is here."""
        return [
            r.id
            for r in self._live()
            if r.acked < self.tick or r.last is None or self.heard.floor(r.id) < r.last.team_sent
        ]

    # -- the run -----------------------------------------------------------------------
    def _say(self, cmd: str, reason: str = "") -> None:
        self.bus.put(self.keys.control(cmd), Control(sender=CONTROL_ID, t=self.t, reason=reason))

    def run(self) -> tuple[str, str]:
        """Run the mission to its end; return (result, reason) and write summary.json."""
        self.bus.subscribe(self.keys.all())
        self.bus.watch_liveliness(self.keys.alive())
        self.bus.token(self.keys.alive(CONTROL_ID))
        try:
            result, reason = self._run()
        except KeyboardInterrupt:
            result, reason = FAILED, INTERRUPTED
        for r in self.robots.values():  # as the mission ended, before the robots leave
            r.alive_at_end = r.alive and r.member
        self.bus.show(self.keys.view(), self.view())  # the final one, before control/end
        self.over = True
        self._say("end", f"{result}: {reason}")
        self._pump(0.05)
        self.recorder.close()
        self.recorder.write_meta(result=result, reason=reason, sim_time=self.t)
        try:
            write_summary(self.run_dir, self.summary(result))
        except OSError as exc:
            log.error("cannot write the summary in %s: %s", self.run_dir, exc.strerror or exc)
        return result, reason

    def _run(self) -> tuple[str, str]:
        if (why := self._await_join()) is not None:
            return FAILED, why
        info = self.mission.file.mission
        for r in self.robots.values():
            r.member = r.alive
        self.recorder.write_meta(joined=time.time())  # all joined: the launcher's wait ends
        if self.resumed:
            at = f"t={self.t:g} s" if self.wall else f"tick {self.tick} (t={self.t:g} s)"
            self._say("resume", f"mission control restarted at {at}")
        else:
            self._say("start")
        self.going = True
        if self.wall:
            return self._run_wall()
        # paced from t = 0 (a resumed clock does not wait for the time already run)
        wall0 = time.monotonic() - (self.t / self.speed if math.isfinite(self.speed) else 0.0)
        while True:
            if self.aborted:
                return FAILED, self.aborted
            self._readmit()
            if (end := self._ended()) is not None:
                return end
            if not self._live() and not self.paused:
                if not self._await_return():
                    return self._none_back()
            elif self.paused:
                self._pump(0.1)
            if not self._live() or self.paused:  # the clock stood still: pace from now
                wall0 = time.monotonic() - self.t / self.speed if math.isfinite(self.speed) else 0
                continue
            self.tick += 1
            self.t = round(self.tick * info.tick, 9)  # no 0.30000000000000004 in the log
            if math.isfinite(self.speed):
                ahead = wall0 + self.t / self.speed - time.monotonic()
                if ahead > 0:
                    self._pump(ahead)  # pace to wall clock, still handling messages
            sent = {r.id: r.last.team_sent if r.last else 0 for r in self._live()}
            self.bus.put(
                self.keys.clock(), Clock(tick=self.tick, t=self.t, dt=info.tick, sent=sent)
            )
            self._await_acks()
            self.touch()  # before the next tick: the bodies that touched stop there

    def _ended(self) -> tuple[str, str] | None:
        """The mission's end, if it has come: abort, all done, time limit or stranded tasks.

        An open mission (``[mission] end = "open"``) ends by the operator, not when done.
        """
        if self.aborted:
            return FAILED, self.aborted
        self.ledger.now = self.t  # for the tasks not to start before their not_before
        if self.finished is not None:  # an open mission the operator ended
            return SUCCEEDED, f"{self.finished} at t={self.t:.1f} s: {self.ledger.tally()}"
        if self.mission.file.mission.end != OPEN:  # an open mission's tasks may all be done
            if self.ledger.all_done():
                return SUCCEEDED, f"all {len(self.ledger.tasks)} tasks done at t={self.t:.1f} s"
            if self.ledger.settled():  # the others canceled by the operator, or failed for it
                ok, how = self.ledger.ends()
                return (SUCCEEDED if ok else FAILED), f"{how} (t={self.t:.1f} s)"
        if self.t >= self.mission.file.mission.time_limit - 1e-9:
            return TIMEOUT, f"time limit {self.mission.file.mission.time_limit:g} s reached"
        if (why := stranded(self.mission, self.robots, self.ledger, self.t)) is not None:
            return FAILED, why
        return None

    def _none_back(self) -> tuple[str, str]:
        """The end when no robot came back within ``rejoin_grace`` of the last leaving."""
        return FAILED, f"no robot is alive (none came back within {self.rejoin_grace:g} s)"

    def summary(self, result: str) -> dict[str, Any]:
        """summary.json: mission, result, sim_time, tasks, robots, collisions, messages."""
        c = self.bus.counters
        sent, received, dropped, refused = (
            c.sent,
            c.received,
            c.dropped_malformed,
            c.dropped_unauthorized,
        )
        for r in self.robots.values():
            if r.last is not None:
                sent += r.last.sent
                received += r.last.received
                dropped += r.last.dropped
                refused += r.last.refused
            r.min_separation = self.contacts.min_separation(r.id)
            r.collisions = self.contacts.collisions(r.id)
        return {
            "mission": self.mission.id,
            "result": result,
            "sim_time": round(self.t, 9),
            "tasks": self.ledger.summary(),
            "robots": [r.summary() for r in self.robots.values()],
            "collisions": self.contacts.count,
            "messages": {
                "sent": sent,
                "received": received,
                "dropped_malformed": dropped,
                "dropped_unauthorized": refused,
            },
        }


def main(
    mission: Mission,
    config: BusConfig,
    run_dir: Path,
    *,
    resume: bool = False,
    **options: Any,
) -> tuple[str, str]:
    """``cams control``: open the bus, run the mission; (result, reason).

    ``options`` are :class:`MissionControl`'s keyword arguments. With ``resume``,
    the mission is rebuilt from ``run_dir``'s recording first and goes on from its
    last tick (:mod:`cams.runtime.resume`; CannotResume if it cannot).
    """
    with Bus(Keys(mission.id), config, SenderCheck(r.id for r in mission.robots)) as bus:
        control = MissionControl(mission, bus, run_dir, **options)
        if resume:
            n = rebuild(control, run_dir)
            control.resumed = True
            at = f"t={control.t:g} s (the field clock)" if control.wall else f"tick {control.tick}"
            log.warning("resuming from %d recorded samples at %s", n, at)
        result, reason = control.run()
    try:
        print(f"cams control: {mission.id}: {result}: {reason}", flush=True)
    except OSError:  # stdout on a full disk: the result is in meta.json or logged
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
    return result, reason
