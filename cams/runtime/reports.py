"""What a robot node tells the bus each tick: its plan, events, activity, progress, state.

The state goes last: it acknowledges the tick (one bus round trip per quantum).
Teammates' messages (activity, progress, obstacles) are numbered and counted, so
that a tick can promise them (:class:`cams.net.messages.Clock`). The mute fault
silences all of it.
"""

from __future__ import annotations

from typing import Any

from cams.motion.segments import COLUMNS
from cams.net.bus import Bus, Keys
from cams.net.messages import (
    Activity,
    Clock,
    Event,
    Message,
    Obstacles,
    Plan,
    Progress,
    State,
    plain,
)


class Reports:
    """The bus output of :class:`cams.runtime.robot_node.RobotNode` (a mixin of it)."""

    _id: str
    bus: Bus
    keys: Keys
    _time: float
    muted: bool
    team_sent: int
    _ack: State | None
    _events: list[Event]
    battery: Any  # a NodeBattery, or None (cams.runtime.battery)

    def _send_progress(self, task: str, t: float | None = None) -> None:
        """Progress as of ``t`` (default now); within tick k, t is in (t_k-1, t_k]."""
        p = self.task_progress(task)
        self._published_progress = p
        self._team_put(
            self.keys.progress(self._id, task),
            Progress(
                task=task,
                t=self._time if t is None else t,
                robot=self._id,
                progress=p,
                done=task in self.done,
            ),
        )

    def _put(self, key: str, message: Message) -> None:
        """Publish, unless the mute fault is on."""
        if not self.muted:
            self.bus.put(key, message)

    def _team_put(self, key: str, message: Activity | Progress | Obstacles) -> None:
        """Publish a message teammates listen to, numbered and counted (see :class:`Clock`)."""
        if not self.muted:
            self.team_sent += 1
            message.n = self.team_sent
            self.bus.put(key, message)

    def say_rejoining(self, force: bool = False) -> None:
        """Ask mission control to take this robot back into the lockstep."""
        if not self.wall and self.lockstep.say_rejoining(force):
            detail = {"tick": self.lockstep.last_tick, "team_sent": self.team_sent}
            ev = Event(robot=self._id, t=self._time, event="rejoining", task=None, detail=detail)
            self._put(self.keys.event(self._id), ev)

    def _publish(self, clock: Clock) -> None:
        k, c = self.keys, self.bus.counters
        plan = self._navigator.trajectory
        retimed = self._navigator.governor.retimes  # a re-timing keeps the object: say it again
        if plan is not None and (plan is not self._last_plan or retimed != self._retimed):
            self._last_plan, self._retimed = plan, retimed
            self._put(
                k.plan(self._id),
                Plan(
                    robot=self._id,
                    t=float(plan.t_start),
                    task=self.active,
                    duration=float(plan.duration),
                    table=[
                        dict(zip(COLUMNS, plain(row), strict=True)) for row in plan.to_records()
                    ],
                ),
            )
        for ev in self._events:
            self._put(k.event(self._id), ev)
        self._events.clear()
        decided = clock.t - clock.dt  # the activity is as of this tick's ALLIANCE update,
        moved = plan is not None and plan is not self._broadcast_plan  # its body's news, at once
        battery = self.battery  # a robot with a battery says its charger claim at once too
        news = battery is not None and battery.news()
        if self.alliance.due_broadcast(decided) or moved or news:  # one instant's claims tie
            a, self._broadcast_plan = self.alliance.broadcast(decided), plan
            self._team_put(
                k.activity(self._id),
                Activity(
                    robot=self._id,
                    t=decided,
                    task=a.task,
                    behavior=self.tasks[a.task].behavior
                    if a.task
                    else (battery.behavior_name if battery else None),
                    progress=a.progress,
                    motivation=a.motivations,
                    pose=list(self._decided_pose),
                    done=dict(self.finishes),
                    **self.traffic.activity(decided),
                    **(battery.activity() if battery is not None else {}),
                ),
            )
            if self.active is not None and self.task_progress(self.active) != (
                self._published_progress
            ):
                self._send_progress(self.active)
        for task, t in self._finished:  # as of the end of the control step it ended in
            self._send_progress(task, t)
        self._finished.clear()
        x, y, th = self.driver.where()
        odometry = self.driver.odometry()
        wl, wr = self._wheels
        self._ack = State(  # last of the tick: acknowledges it
            robot=self._id,
            tick=clock.tick,
            t=clock.t,
            pose=[float(x), float(y), float(th)],
            v=float(odometry.v),
            omega=float(odometry.omega),
            wheels=[wl, wr],
            distance=float(odometry.distance),
            energy=float(odometry.energy),
            clearance=self.clearance(x, y),
            task=self.active,
            replans=self.replans,
            takeovers=self.takeovers,
            team_sent=self.team_sent,
            sent=c.sent + 1,
            received=c.received,
            dropped=c.dropped_malformed,
            refused=c.dropped_unauthorized,
            **(battery.state() if battery is not None else {}),
        )
        self._put(k.state(self._id), self._ack)
