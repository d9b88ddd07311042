"""The robot node behind ``cams robot``: one robot's body, behaviours and ALLIANCE on the bus.

The node is driven by mission control's clock. On each ``clock`` tick (a quantum
of ``dt`` simulated seconds) it:

1. takes in every teammate message sent before the tick — all that the tick
   says were sent, in an order fixed by their contents (activity → ALLIANCE,
   progress → best-known task progress, obstacles → the map); see
   :class:`cams.runtime.inbox.TeamInbox`;
2. runs one ALLIANCE update at the start of the quantum and starts/stops
   behaviours when the active set changes (a takeover resumes at the team's
   recorded progress);
3. sub-steps the active behaviour (PP: navigator → wheel speeds) and the
   simulated body at the model's control rate inside the quantum;
4. senses hidden obstacles near the true pose and shares them (``robot/<id>/obstacles``);
5. publishes events, ``activity`` (when ALLIANCE's rate rho says so),
   ``progress``, and last ``state``, which acknowledges the tick — one bus round
   trip per quantum.

What a node knows when it steps therefore never depends on thread or network
timing, and a seeded mission is repeatable. Liveliness (a teammate lost) is the
one input taken as it comes: it is a fault, not part of the plan. So that a
merely slow first tick is not taken for a hung robot (control's ack timeout, a
fault too), the node loads PP's compiled search before it joins.

The node is the production :class:`cams.behavior.RobotHandle`; the loop that
serves it as a process is :mod:`cams.runtime.robot_process`.
"""

from __future__ import annotations

import dataclasses
import logging
import time
from typing import Any

import numpy as np

from cams.config.mission import Mission, TaskSpec
from cams.config.registry import load_behavior, load_driver
from cams.config.robot_model import RobotModel
from cams.drivers.driver import Driver, DriverRobot
from cams.motion.navigation import Navigator
from cams.net.bus import CONTROL_ID, Bus, Inbound, Keys
from cams.net.messages import (
    Activity,
    Admit,
    Clock,
    Event,
    Obstacles,
    Progress,
    State,
    plain,
)
from cams.runtime.battery import NodeBattery
from cams.runtime.blocked import Blocks
from cams.runtime.estimates import TeamEstimator
from cams.runtime.faults import wheels_told
from cams.runtime.inbox import TeamInbox
from cams.runtime.ledger import Holders
from cams.runtime.lifecycle import CANCELED, DONE, FAILED, PREEMPTED, Lifecycle
from cams.runtime.rejoin import Lockstep
from cams.runtime.reports import Reports
from cams.runtime.sanity import Sense
from cams.runtime.traffic import Traffic
from cams.team.alliance import Alliance, TeammateActivity
from cams.team.behavior import Behavior, Pose, RobotIdentity, SensoryFeedback, Status, StepResult
from cams.team.learning import Performance
from cams.world.sensing import RangeSensor
from cams.world.site import Clearance, Incline, SiteMaps, site_maps
from cams.world.terrain import CellLookup, terrain_from_mission

log = logging.getLogger("cams.robot")


class RobotNode(Reports, RobotIdentity):
    """One robot: body, navigator, behaviours (one per behaviour set) and ALLIANCE."""

    def __init__(
        self, mission: Mission, robot_id: str, bus: Bus, performance: Performance | None = None
    ):
        self._mission = mission
        self._id = robot_id
        self.bus = bus
        self.keys: Keys = bus.keys
        self.spec = mission.robot(robot_id)
        self._model: RobotModel = mission.model_of(robot_id)
        index = [r.id for r in mission.robots].index(robot_id)
        terrain = terrain_from_mission(mission)
        self.prior = site_maps(mission, self._model, include_hidden=False, terrain=terrain)
        self.truth = dataclasses.replace(  # the true world: the prior map and hidden obstacles
            self.prior, include_hidden=True, forbidden=self.prior.forbidden | self.prior.hidden
        )
        self.grid = CellLookup(self.truth.terrain)
        self._clearance = Clearance(self.truth)
        self.sensor = RangeSensor(self._model.sensor, self.prior, self.truth)
        self.driver: Driver = load_driver(self.spec.driver.name)(self.spec.driver.params)
        self.driver.setup(
            DriverRobot(
                id=robot_id,
                model=self._model,
                start=tuple(self.spec.start),  # type: ignore[arg-type]
                seed=mission.file.mission.seed * 1009 + index,
                roughness=lambda x, y: float(self.truth.roughness[self.grid.cell(x, y)]),
                session=bus.session,
                wake=bus.nudge,
                slope=Incline(self.truth.terrain),
            )
        )
        self.known = self.prior.forbidden.copy()  # prior map plus obstacles learnt so far
        self._navigator = Navigator(self._model, self._belief(), mission.file.planner)
        self.behaviors: dict[str, Behavior] = {}
        self.lifecycle = Lifecycle(self, mission.file.mission.step_budget)  # faults told
        self.blocks = Blocks(self)  # what it cannot start, told (cams.runtime.blocked)
        self.estimates = TeamEstimator(self)  # reads the behaviours and tasks when asked
        self.alliance = Alliance.from_mission(mission, robot_id, self.estimates, performance)
        self.tasks: dict[str, TaskSpec] = {
            t.id: t for t in mission.tasks if t.id in self.alliance.sets
        }
        for tid, task in self.tasks.items():
            behavior = load_behavior(task.behavior)()
            behavior.setup(self)
            self.behaviors[tid] = behavior
        self.done: set[str] = set()
        self.finishes: dict[str, tuple[str, float]] = {}  # task → (finisher, t): Activity.done
        self.wall = mission.file.mission.clock == "wall"  # the field clock: no lockstep
        self.started = False  # heard control/start (the field clock runs from then)
        self.failed: set[str] = set()
        self.withheld: set[str] = set()  # feedback false by the operator's order (robot_orders)
        self.active: str | None = None
        self._time = 0.0
        self._pose: Pose = tuple(self.spec.start)  # type: ignore[assignment]
        self._decided_pose: Pose = self.driver.where()  # the pose its activity reports
        self._wheels = (0.0, 0.0)
        self.wheel_scale, self.collided = 1.0, False  # wheels: a fault's factor; a contact: 0
        self._trouble: str | None = None  # why the driver cannot drive the body (None: it can)
        self._tracked: float | None = None  # mission time of a real body's last control step
        self._events: list[Event] = []
        self._blocked: str | None = None  # task whose goal a replan found unreachable
        self._published_progress: float | None = None
        self._last_plan: Any = None  # the trajectory last published on robot/<id>/plan
        self._retimed = 0  # the governor's re-timings of it when it was published
        self._broadcast_plan: Any = None  # the trajectory its last activity told of
        self.replans = 0
        self.takeovers = 0
        self.ended: str | None = None
        self.control_seen = False
        self.team_sent = 0  # own activity, progress and obstacles messages
        self.inbox = TeamInbox(robot_id)
        self.holders = Holders(mission)  # a teammate's progress counts only from the holder
        self._finished: list[tuple[str, float]] = []  # ended tasks: progress after the activity
        self.sense = Sense(mission, terrain.shape)
        self.lockstep = Lockstep(robot_id)
        self._ack: State | None = None  # the state that acknowledged the last tick stepped
        self.muted = False  # the mute fault: publish nothing
        self.control_lost: float | None = None  # wall time control's token went away
        self.traffic = Traffic(self)  # teammates' bodies: separation kept (cams.runtime.traffic)
        self._taken = self.traffic.taken  # where a standoff may not be: teammates' bodies
        self.battery = NodeBattery.of(self)  # None without a [battery] (cams.runtime.battery)

    # -- RobotHandle (id, model, mission, navigator: RobotIdentity) ---------------------
    @property
    def time(self) -> float:
        """Simulated time at the start of the current control step."""
        return self._time

    @property
    def pose(self) -> Pose:
        """Measured pose at the start of the current control step."""
        return self._pose

    def _belief(self) -> SiteMaps:
        """The prior site maps with every obstacle learnt so far forbidden."""
        return dataclasses.replace(self.prior, forbidden=self.known.copy())

    def drive(self, wheel_left: float, wheel_right: float) -> None:
        """Wheel speeds (rad/s) held until the next call; a stall or slow fault scales them."""
        self._wheels = (float(self.wheel_scale * wheel_left), float(self.wheel_scale * wheel_right))

    @property
    def idle(self) -> bool:
        """Whether it runs no behaviour set: no task and, with a battery, no recharge."""
        return self.active is None and (self.battery is None or not self.battery.recharging)

    @property
    def immobile(self) -> bool:
        """Whether it cannot move now, so teammates go round it or give up on waiting.

        Its wheels told 0 (a stall, a contact), a stall PP judged, or a body its
        driver cannot drive.
        """
        return (
            self.collided
            or self.wheel_scale == 0.0
            or self._navigator.governor.stalled
            or self._trouble is not None
        )

    def give_up(self, why: str) -> None:
        """Fail the active task once the robot stands: its goal is out of reach for now."""
        if self.active is not None:
            self._blocked = self.active
            self.emit("goal_blocked", reason=why)

    def task_progress(self, task_id: str) -> float:
        """Best-known progress of a task: own work, teammates' broadcasts and progress."""
        return 1.0 if task_id in self.done else self.alliance.progress(task_id)

    def roughness_at(self, x: float, y: float) -> float:
        """Prior-map roughness at the nearest sample."""
        return float(self.prior.roughness[self.grid.cell(x, y)])

    def emit(self, kind: str, **fields: Any) -> None:
        """Queue an event for ``robot/<id>/event`` (sent with this tick's messages)."""
        if kind == "replanned":
            self.replans += 1
        task = fields.pop("task", self.active)
        self._events.append(
            Event(
                robot=self._id,
                t=self._time,
                event=kind,
                task=task if isinstance(task, str) else None,
                detail=plain(fields),
            )
        )

    # -- bus input ---------------------------------------------------------------------
    def handle(self, inbound: Inbound) -> None:
        """Take in one bus message; a teammate's team message waits for its tick (the inbox)."""
        if self.sensible(inbound) and not self.inbox.hold(inbound, self.bus.refuse):
            self._take_in(inbound)

    def sensible(self, inbound: Inbound) -> bool:
        """Whether a decoded message makes sense here; nonsense is dropped and counted."""
        last = self.lockstep.last_tick  # a tick may jump ahead only to re-admit (the lockstep)
        tick = inbound.message.tick if isinstance(inbound.message, Clock) else last + 1
        why = self.sense.nonsense(inbound, last if tick <= last else None)
        if why is not None:
            self.bus.drop(inbound.key, why)
        return why is None

    def _take_in(self, inbound: Inbound) -> None:
        msg = inbound.message
        if inbound.kind == "alive":
            if inbound.ident == CONTROL_ID:
                self.control_seen = self.control_seen or bool(inbound.alive)
                if not inbound.alive and self.control_seen:
                    self.control_lost = time.monotonic()  # the process ends after a grace
                    log.warning("mission control's token went away; keeping state, waiting for it")
                elif inbound.alive and self.control_lost is not None:
                    self.control_lost = None  # the link healed: ask to be taken back
                    log.warning("mission control is back" + ("" if self.wall else "; rejoining"))
                    self.say_rejoining(force=True)
            elif not inbound.alive and inbound.ident != self._id:
                self.alliance.lost(inbound.ident or "", self._time)
                self.holders.let_go(inbound.ident or "", self._time)
                self.traffic.lost(inbound.ident or "")
                if self.battery is not None:
                    self.battery.lost(inbound.ident or "")
        elif isinstance(msg, Activity) and msg.robot != self._id:
            self.holders.hear(msg)
            if self.battery is not None:
                self.battery.hear(msg)
            self.traffic.hear(msg)
            self.estimates.saw(msg)  # before ALLIANCE hears of a claim it may estimate
            finished = self._own_finishes(msg)
            self.alliance.hear(
                TeammateActivity(
                    msg.robot,
                    msg.t,
                    msg.task,
                    min(max(msg.progress, 0.0), 1.0),
                    msg.motivation,  # read only: a host hands its robots one message
                    finished,
                )
            )
        elif isinstance(msg, Progress) and msg.robot != self._id:
            if why := self.holders.refusal(msg):
                self.bus.refuse(inbound.key, why)
                return
            self.alliance.record_progress(msg.task, min(max(msg.progress, 0.0), 1.0))
            if msg.done:
                self.done.add(msg.task)
                self.finishes.setdefault(msg.task, (msg.robot, msg.t))
                self.alliance.completed(msg.task, msg.robot, msg.t)
        elif isinstance(msg, Obstacles) and msg.robot != self._id:
            self._learn(msg.cells)
        elif isinstance(msg, Admit):
            self.lockstep.take(msg)
        elif inbound.kind == "control" and inbound.ident == "start":
            self.started = self.started or msg.sender == CONTROL_ID
        elif inbound.kind == "control" and inbound.ident == "resume":
            self.lockstep.control_restarted |= msg.sender == CONTROL_ID  # else: a pause ended
        elif inbound.kind == "control" and inbound.ident in ("end", "abort"):
            self.ended = f"control/{inbound.ident}: {getattr(msg, 'reason', '')}"
        elif inbound.kind == "control" and inbound.ident in ("fault", "contact"):  # --fault
            self.wheel_scale, self.collided = wheels_told(inbound.ident, msg, self)
            if self.battery is not None:
                self.battery.told(msg.reason)

    def _own_finishes(self, a: Activity) -> tuple[str, ...]:
        """The sender's own finishes in ``a.done`` that count by the ledger's rule, now done."""
        if not (new := self.holders.own_finishes(a, self.finishes)):
            return ()  # the common case, on every activity heard: nothing new
        own = tuple(t for t in new if t in self.tasks)
        self.done.update(own)
        for task in own:
            self.finishes.setdefault(task, a.done[task])
        return own

    # -- one quantum -------------------------------------------------------------------
    def tick(self, clock: Clock) -> None:
        """Advance from ``clock.t - clock.dt`` to ``clock.t`` and publish; then acknowledge."""
        t0 = clock.t - clock.dt
        self._time = t0
        self._decided_pose = self.driver.where()
        self._pose = self.driver.pose().pose
        if self.battery is not None:
            self.battery.tick(clock.dt)  # the charge; at 0 it stops dead and leaves the team
        self._select(t0)
        self.traffic.tick(t0)
        if (trouble := self.driver.trouble()) != self._trouble:  # e.g. odometry gone stale
            self._trouble = trouble
            self.emit("driver_trouble" if trouble else "driver_ok", reason=trouble or "")
        if (lost := self.driver.lost()) is not None:  # its body is gone: leave the team
            self.emit("body_lost", reason=lost)
            self.ended = lost
        if self.idle and self._wheels == (0.0, 0.0) and not self.traffic.driving:
            self.driver.hold(clock.dt)  # parked with nothing to do: no control sub-steps
        else:
            self._control(t0, clock.dt)
        for kind, fields in self._navigator.governor.pop_events():  # PP's interventions
            self.emit(kind, **fields)
        self._time = clock.t
        self._sense()
        self._publish(clock)

    def _control(self, t0: float, dt: float) -> None:
        """The control sub-steps of one quantum: the behaviour at the control rate, the body."""
        if not self.driver.steppable:  # a real body keeps its own time: one step, on it, now
            self.track(t0 + dt)
            return
        n = max(1, round(dt * self._model.tracking.control_rate))
        h = dt / n
        for i in range(n):
            self._time = t0 + i * h
            if i:
                self._pose = self.driver.pose().pose
            self._step(h)
            self.driver.advance(h)

    def track(self, now: float) -> None:
        """One control step of a real body at mission time ``now``, on its newest odometry.

        The field clock's loop calls it whenever the driver has fresh odometry
        (:meth:`cams.drivers.driver.Driver.fresh`), so tracking closes its loop at
        the odometry's rate and with its delay, between the quanta too.
        """
        h = (
            now - self._tracked
            if self._tracked is not None
            else 1.0 / self._model.tracking.control_rate
        )
        if h <= 0.0:  # stepped on odometry just now: the quantum's command is that one
            self.driver.wheels(*self._wheels)
            return
        self._tracked = self._time = now
        self._pose = self.driver.pose().pose
        self._step(h)

    def _step(self, h: float) -> None:
        """The behaviour (or a step aside) for ``h`` seconds; its wheel rates to the driver."""
        if self.active is not None:
            self._step_behavior(h)
        elif not self.idle and self.battery is not None:  # the implicit recharge set
            self.battery.step(h)
        elif self.traffic.driving:  # stepping aside with no task
            self.drive(*self._navigator.step(self._time, self._pose, h))
        self.driver.wheels(*self._wheels)

    def _select(self, now: float) -> None:
        def applicable(j: str) -> bool:
            done = j in self.done or j in self.failed or j in self.withheld
            task = self.tasks[j]  # not before its earliest start, and its behaviour's feedback
            ready = not done and now >= task.not_before - 1e-9
            ready = ready and self.behaviors[j].applicable(task)
            return ready and (self.battery is None or self.battery.fits(j))  # energy-feasible

        active = self.alliance.update(now, SensoryFeedback(applicable, self.tasks), self.done)
        for ev in self.alliance.pop_events():
            if ev.kind == "takeover":
                self.takeovers += 1
            self._events.append(
                Event(
                    robot=self._id,
                    t=ev.time,
                    event=ev.kind,
                    task=ev.task,
                    detail=ev.data | ({"detail": ev.detail} if ev.detail else {}),
                )
            )
        if active != self.active:
            if (was := self.active) is not None:  # failed while held: the operator's cancel
                self.lifecycle.stop(
                    self.behaviors[was], was, CANCELED if was in self.failed else PREEMPTED
                )
            self.active = active
            self._published_progress = None
            if active is not None and not self.lifecycle.start(
                self.behaviors[active], self.tasks[active], self.task_progress(active)
            ):
                self.failed.add(active)  # its start raised: told, and a teammate's to take
                self.active = None
            if self.active is None:
                self.drive(0.0, 0.0)
        self.blocks.look()
        if self.battery is not None:
            self.battery.select(now, active)

    def _step_behavior(self, h: float) -> None:
        assert self.active is not None
        task = self.active
        traj = self._navigator.trajectory
        if task == self._blocked and (traj is None or self._time >= traj.t_end):  # unreachable
            self._blocked = None
            result = StepResult(Status.FAILURE, self.task_progress(task))
        else:
            result = self.lifecycle.step(self.behaviors[task], task, h)
        progress = min(max(result.progress, 0.0), 1.0)
        self.alliance.record_progress(task, progress)
        if result.status is Status.RUNNING:
            return
        self.lifecycle.stop(
            self.behaviors[task], task, DONE if result.status is Status.SUCCESS else FAILED
        )
        if result.status is Status.SUCCESS:
            self.done.add(task)
            self.finishes[task] = (self._id, self._time + h)
            log.info("t=%.2f finished task %s", self._time + h, task)  # also with control away
            self.emit("finished", task=task)
            ratio = self.alliance.completed(task, self._id, self._time + h)
            if ratio is not None:  # cams run --learn collects these
                self.emit(
                    "performance", task=task, key=self.estimates.kind(self._id, task), ratio=ratio
                )
        else:
            self.failed.add(task)
            self.emit("fault", task=task, reason="behaviour failed")
        self._finished.append((task, self._time + h))  # sent after this tick's activity
        self.active = None
        self.drive(0.0, 0.0)

    def _sense(self) -> None:
        """Hidden obstacles in the sensor's range and field of view become known and shared."""
        where = self.driver.where()
        cells = self.sensor.sense(where)
        if not len(cells):
            return
        x, y, _ = where
        self.emit("obstacle_seen", cells=len(cells), at=[x, y], clearance=self.clearance(x, y))
        self._team_put(
            self.keys.obstacles(self._id),
            Obstacles(robot=self._id, t=self._time, cells=cells.tolist()),
        )
        self._learn(cells)

    def _learn(self, cells: np.ndarray | list[list[int]]) -> None:
        """Forbid newly known obstacle cells and tell PP (``Navigator.update_map``).

        If the trajectory still to be driven crosses one, PP inserts a stop
        segment, replans with D* Lite from where the robot comes to rest and
        appends a startup segment; each step becomes an event.
        """
        cells = np.asarray(cells, dtype=np.int64).reshape(-1, 2)
        rows, cols = cells[:, 0], cells[:, 1]
        cells = cells[(rows >= 0) & (rows < self.grid.rows) & (cols >= 0) & (cols < self.grid.cols)]
        new = cells[~self.known[cells[:, 0], cells[:, 1]]]
        self.sensor.forget(new)  # known now: never reported again by this robot
        if not len(new):
            return
        self.known[new[:, 0], new[:, 1]] = True
        self.remap()

    def remap(self, caps: np.ndarray | None = None) -> None:
        """Tell PP the map (``known``) or the speed ``caps`` changed: replan or re-time."""
        result = self._navigator.update_map(self._belief(), self._time, caps)
        x, y, _ = self.driver.where()
        if result.unreachable is not None:
            self._blocked = self.active  # fails once the stop segment has come to rest
        for kind, fields in result.events():
            if kind == "stop_inserted":
                fields["clearance"] = self.clearance(x, y)
            elif kind == "replanned":  # the map it replanned on: prior plus these cells
                fields["known"] = int((self.known & ~self.prior.forbidden).sum())
            self.emit(kind, **fields)

    def clearance(self, x: float, y: float) -> float | None:
        """Metres from (x, y) to forbidden space on the true map (None if there is none)."""
        return self._clearance.at(x, y)
