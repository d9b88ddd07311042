"""Mission control: the simulated clock in lockstep, the task ledger, the end and the summary.

Control publishes ``clock`` ticks of ``mission.tick`` simulated seconds. After each
tick it waits until every live robot has acknowledged it (``robot/<id>/ack``) and
control has every team message the acknowledgement counts (zenoh keeps order per
key only: a robot's last progress may come after its state), or ``ack_timeout``
wall seconds passed, so a dead or hung robot cannot stall the team; liveliness
(``alive/<id>``) removes a dead robot at once. The tick a mission ends at
therefore never depends on arrival order. With a finite ``speed`` a tick is not
published before its wall-clock time, ``t / speed``.

Everything on the bus is recorded (:mod:`cams.net.record`). Progress messages keep
the task ledger; the mission succeeds when every task is done, times out at the
time limit, and fails when no robot is left alive or on abort.
"""

from __future__ import annotations

import logging
import math
import queue
import time
from pathlib import Path
from typing import Any

from cams.config.mission import Mission
from cams.net.bus import CONTROL_ID, Bus, BusConfig, Keys
from cams.net.messages import Clock, Control
from cams.net.record import Recorder, write_summary
from cams.net.senders import SenderCheck
from cams.runtime.ledger import RobotEntry, TaskLedger
from cams.runtime.sanity import Sense

log = logging.getLogger("cams.control")

SUCCEEDED, FAILED, TIMEOUT = "succeeded", "failed", "timeout"
TEAM = ("activity", "progress", "obstacles")  # the messages State.team_sent counts
INTERRUPTED = "interrupted (Ctrl-C)"  # the reason of a run ended by SIGINT


class MissionControl:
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
    ):
        self.mission = mission
        self.bus = bus
        self.keys = bus.keys
        self.run_dir = Path(run_dir)
        self.speed = mission.file.mission.speed if speed is None else speed
        self.ack_timeout = ack_timeout
        self.join_timeout = join_timeout
        self.ledger = TaskLedger(mission)
        self.sense = Sense(mission)
        self.robots = {r.id: RobotEntry(r.id) for r in mission.robots}
        self.heard = dict.fromkeys(self.robots, 0)  # team messages received per robot
        self.recorder = Recorder(
            self.run_dir, {"mission": mission.id, "mission_file": str(mission.path)}
        )
        self.t = 0.0
        self.tick = 0
        self.paused = False
        self.aborted: str | None = None

    # -- inbound -----------------------------------------------------------------------
    def _take(self, timeout: float) -> bool:
        """Record and handle the next sample, waiting up to ``timeout``; False if none came."""
        try:
            item = self.bus.raw(timeout)
        except queue.Empty:
            return False
        self.receive(item)
        return True

    def receive(self, item: tuple[str, bytes | None, float, bool | None]) -> None:
        """Record one sample, then act on it if it decodes and makes sense (else count it)."""
        key, payload, received, alive = item
        self.recorder.write(received, key, payload, alive)
        inbound = self.bus.decode(item)
        if inbound is None:
            return
        why = self.sense.nonsense(inbound)
        if why is None:
            self._handle(inbound)
        else:
            self.bus.drop(key, why)

    def _pump(self, duration: float) -> None:
        """Handle messages for ``duration`` wall seconds, then everything still queued."""
        deadline = time.monotonic() + duration
        while (left := deadline - time.monotonic()) > 0:
            self._take(left)
        while self._take(0.0):
            pass
        self.recorder.flush()

    def _handle(self, inbound: Any) -> None:
        msg = inbound.message
        if inbound.kind == "alive":
            robot = self.robots.get(inbound.ident or "")
            if robot is not None:
                robot.alive = bool(inbound.alive)
                robot.joined = robot.joined or robot.alive
                if not robot.alive:
                    log.warning("robot %s lost at t=%.2f s", robot.id, self.t)
        elif inbound.kind == "state" and msg.robot in self.robots:
            self.robots[msg.robot].update(msg)
            self.ledger.held(msg)
        elif inbound.kind in TEAM:
            if msg.robot in self.heard:
                self.heard[msg.robot] += 1
            if inbound.kind in ("activity", "progress"):
                why = self.ledger.take(msg)
                if why:
                    self.bus.refuse(inbound.key, why)
        elif inbound.kind == "event":
            log.info(
                "t=%.2f %s: %s %s %s", msg.t, msg.robot, msg.event, msg.task or "", msg.detail or ""
            )
        elif inbound.kind == "control" and msg.sender != CONTROL_ID:
            if inbound.ident == "pause":
                self.paused = True
            elif inbound.ident == "resume":
                self.paused = False
            elif inbound.ident == "abort":
                self.aborted = msg.reason or f"aborted by {msg.sender}"

    def _live(self) -> list[RobotEntry]:
        return [r for r in self.robots.values() if r.alive]

    def _late(self) -> list[str]:
        """Live robots that have not acknowledged the current tick, or not all it said is here."""
        return [
            r.id
            for r in self._live()
            if r.acked < self.tick or r.last is None or self.heard[r.id] < r.last.team_sent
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
            r.alive_at_end = r.alive
        self._say("end", f"{result}: {reason}")
        self._pump(0.05)
        self.recorder.write_meta(result=result, reason=reason, sim_time=self.t)
        self.recorder.close()
        write_summary(self.run_dir, self.summary(result))
        return result, reason

    def _run(self) -> tuple[str, str]:
        deadline = time.monotonic() + self.join_timeout
        while not all(r.joined for r in self.robots.values()):
            if self.aborted:
                return FAILED, self.aborted
            if time.monotonic() > deadline:
                missing = ", ".join(r.id for r in self.robots.values() if not r.joined)
                return FAILED, f"robots did not join within {self.join_timeout:g} s: {missing}"
            self._pump(0.05)
        info = self.mission.file.mission
        self._say("start")
        wall0 = time.monotonic()
        while True:
            if self.aborted:
                return FAILED, self.aborted
            if self.ledger.all_done():
                return SUCCEEDED, f"all {len(self.ledger.tasks)} tasks done at t={self.t:.1f} s"
            if self.t >= info.time_limit - 1e-9:
                return TIMEOUT, f"time limit {info.time_limit:g} s reached"
            if not self._live():
                return FAILED, "no robot is alive"
            if self.paused:
                self._pump(0.1)
                wall0 = time.monotonic() - self.t / self.speed if math.isfinite(self.speed) else 0
                continue
            self.tick += 1
            self.t = round(self.tick * info.tick, 9)  # no 0.30000000000000004 in the log
            if math.isfinite(self.speed):
                ahead = wall0 + self.t / self.speed - time.monotonic()
                if ahead > 0:
                    self._pump(ahead)  # pace to wall clock, still handling messages
            sent = {r.id: r.last.team_sent for r in self._live() if r.last is not None}
            self.bus.put(
                self.keys.clock(), Clock(tick=self.tick, t=self.t, dt=info.tick, sent=sent)
            )
            self._await_acks()

    def _await_acks(self) -> None:
        deadline = time.monotonic() + self.ack_timeout
        while late := self._late():
            left = deadline - time.monotonic()
            if left <= 0:
                log.warning(
                    "tick %d (t=%.2f s): no ack (or not all it counts) from %s within %g s; "
                    "going on",
                    self.tick,
                    self.t,
                    ", ".join(late),
                    self.ack_timeout,
                )
                break
            self._take(left)
        self.recorder.flush()

    def summary(self, result: str) -> dict[str, Any]:
        """summary.json: mission, result, sim_time, tasks, robots, messages."""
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
        return {
            "mission": self.mission.id,
            "result": result,
            "sim_time": round(self.t, 9),
            "tasks": self.ledger.summary(),
            "robots": [r.summary() for r in self.robots.values()],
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
    speed: float | None = None,
    ack_timeout: float = 10.0,
    join_timeout: float = 60.0,
) -> tuple[str, str]:
    """``cams control``: open the bus, run the mission; (result, reason)."""
    with Bus(Keys(mission.id), config, SenderCheck(r.id for r in mission.robots)) as bus:
        control = MissionControl(
            mission, bus, run_dir, speed=speed, ack_timeout=ack_timeout, join_timeout=join_timeout
        )
        result, reason = control.run()
    print(f"cams control: {mission.id}: {result}: {reason}", flush=True)
    return result, reason
