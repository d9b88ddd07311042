"""A robot node's battery: its charge, the energy-feasible choice and the ``recharge`` set.

Only a robot whose model has a ``[battery]`` has one (:meth:`NodeBattery.of`);
every other robot behaves as if this module did not exist. Each tick the node
calls, in this order:

1. :meth:`NodeBattery.tick` — the charge: the energy the body drew over the last
   quantum taken out (a real body's driver reports the charge itself:
   ``BatteryState.percentage``), a charger's ``charge_power`` put in while the
   robot stands at its slot. At 0 the robot stops dead, says ``depleted`` and
   leaves the team (its process ends, so its teammates take its task over as
   from a failed robot).
2. :meth:`NodeBattery.fits` inside ALLIANCE's sensory feedback — a task set is
   ready only if ``Behavior.energy`` of the task from here plus the energy from
   the task's end to the nearest charger fits in the charge above ``reserve``
   (re-estimated every :data:`RECHECK` s; to take a task, the time L-ALLIANCE
   learnt tasks take beyond their estimates counts as standing at idle power). A
   held task that no longer fits is released, its progress kept for whoever
   takes it; charged, a robot drives off its slot unless a task takes it away.
3. :meth:`NodeBattery.select` — the ``recharge`` set's motivation
   (:mod:`cams.team.charging`); at theta it claims a charger and runs the stock
   ``recharge`` behaviour (``behaviors/recharge.py``) until charged.
"""

from __future__ import annotations

import math
from typing import Any

from cams.config.chargers import RECHARGE, slot_points, slot_spacing
from cams.config.params import task_points
from cams.config.registry import load_behavior
from cams.net.messages import Activity, State
from cams.runtime.faults import parse_fault
from cams.team.behavior import Behavior, Status
from cams.team.charging import (
    THRESHOLD,
    THRESHOLD_CHARGE,
    ChargerBook,
    RechargeSet,
    recharge_policy,
)
from cams.team.estimate import travel
from cams.team.reach import full_charge
from cams.world.battery import Charge

RECHECK = 2.0  # simulated s an energy estimate of a task is kept
RECHOOSE = 1.0  # simulated s between a queued robot's looks for a free charger
STUCK = 30.0  # simulated s no nearer its charger before it tries another
FULL = 1.0 - 1e-9
HELD_SLACK = 0.5  # share of the reserve a held task may run into before it is let go
BAND = 0.25  # after a charge, the recharge set waits for the charge to fall this share of
# the way from recharge_to to the reserve


class NodeBattery:
    """The battery of one :class:`cams.runtime.robot_node.RobotNode` (see the module docstring)."""

    def __init__(self, node: Any):  # a RobotNode (which imports this module)
        self.node = node
        mission, model = node.mission, node.model
        self.spec = model.battery
        start = node.spec.charge
        self.charge = Charge(self.spec, 1.0 if start is None else start)
        self.measured = not node.driver.steppable  # a real body: its driver reports the charge
        battery_robots = [mission.model_of(r.id) for r in mission.robots]
        battery_robots = [m for m in battery_robots if m.battery is not None]
        spacing = slot_spacing(
            [m.geometry.footprint_radius for m in battery_robots],
            [m.safety.separation for m in battery_robots],
        )
        self.chargers = {c.id: c for c in mission.file.chargers}
        self.slots = {c.id: slot_points(c, spacing) for c in mission.file.chargers}
        self.spacing = spacing
        taus = [p.tau for p in node.alliance.sets.values()]
        self.book = ChargerBook(
            node.id, {c.id: c.slots for c in mission.file.chargers}, max(taus, default=3.0)
        )
        defaults = mission.file.alliance
        self.motivation = RechargeSet(defaults.theta, defaults.delta_fast, self.spec)
        self.policy = recharge_policy()
        self.full_charge = full_charge(model)  # s from reserve to recharge_to
        self.behavior: Behavior = load_behavior(RECHARGE)()
        self.behavior.setup(node)
        self.recharging = False
        self.plugged: str | None = None  # "charger/slot" while it charges
        self._drawn = node.driver.odometry().energy  # J the body had drawn at the last tick
        self._needs: dict[tuple[str, bool], tuple[float, float]] = {}  # → (when, joules)
        self._ready: dict[str, bool] = {}  # this tick's ready sets → fit by energy
        self.stranded = self.fitting = False
        self._said: tuple[str | None, int | None] = (None, None)
        self._looked = -math.inf
        self._said_low = False
        self._topped = False  # charged, and not below recharge_to since
        self._wait: tuple[str, tuple[float, float]] | None = None  # charger, where to queue
        self._leave: tuple[str, tuple[float, float]] | None = None  # charged: where to drive off
        self._best: tuple[float, float, Any] = (math.inf, 0.0, None)  # nearest to its goal, when
        self._shun: dict[str, float] = {}  # charger → until when it passes it over

    @classmethod
    def of(cls, node: Any) -> NodeBattery | None:
        """The node's battery, or None when its model has none."""
        return cls(node) if node.model.battery is not None else None

    # -- the charge ----------------------------------------------------------------------
    def tick(self, dt: float) -> None:
        """The charge at the start of a quantum; a flat battery ends the robot."""
        node, charge = self.node, self.charge
        drawn = node.driver.odometry().energy
        if self.measured and (level := node.driver.battery()) is not None:
            charge.set(level)
            if self.plugged:
                charge.charging_time += dt
        else:
            charge.draw(drawn - self._drawn)
            if self.plugged:
                charge.put(dt)
        self._drawn = drawn
        if charge.depleted and node.ended is None:
            self.book.claim(None, node.time)
            if self.recharging:
                self.behavior.stop()
                self.recharging, self.plugged = False, None
            node.driver.stop()
            node.wheel_scale = 0.0  # stops dead: no wheel turns again
            x, y, _ = node.driver.where()
            node.emit("depleted", at=[x, y], charges=charge.charges)
            node.ended = "depleted: the battery is flat"

    def resume(self, s: State) -> None:
        """A restarted node takes up its charge and counters from its last known state."""
        c = self.charge
        if s.charge is not None:
            c.set(s.charge)
            c.lowest = s.charge
        c.charges, c.charging_time, c.depleted = s.charges, s.charging_time, s.depleted
        self._drawn = self.node.driver.odometry().energy  # drawn before: already paid

    def told(self, reason: str) -> None:
        """A ``control/fault`` ``ROBOT@S:battery:CHARGE`` for this robot sets its charge."""
        try:
            fault = parse_fault(reason)
        except ValueError:
            return
        if fault.robot == self.node.id and fault.kind == "battery" and fault.arg is not None:
            self.charge.set(fault.arg)

    def state(self) -> dict[str, Any]:
        """The battery fields of the robot's State."""
        c = self.charge
        return dict(
            charge=c.level, charges=c.charges, charging_time=c.charging_time, depleted=c.depleted
        )

    # -- energy-feasible choice ----------------------------------------------------------
    def fits(self, task_id: str) -> bool:
        """Sensory feedback's energy term: whether set ``task_id`` may be ready now."""
        level = self.charge.level
        if self.policy == THRESHOLD:
            ok = level >= THRESHOLD_CHARGE
        elif self.recharging and level < self.spec.recharge_to:
            self._ready[task_id] = False  # charging anyway: no estimate needed yet
            return False
        else:
            # half the reserve absorbs an estimate's wobble: of a held task, or just charged for
            held = task_id == self.node.active
            loose = held or self._topped
            slack = HELD_SLACK * self.spec.reserve * self.charge.capacity if loose else 0.0
            ok = self.need(task_id, learnt=not held) <= self.charge.spare + slack
        if not ok and task_id == self.node.active:  # it lets its task go, progress kept
            need = self._needs[task_id, False][1] if (task_id, False) in self._needs else 0.0
            self.node.emit("energy_short", need=need, spare=self.charge.spare)
        self._ready[task_id] = ok
        return ok and not self.recharging

    def need(self, task_id: str, learnt: bool = True) -> float:
        """Joules to finish the task from here and reach the nearest charger from its end.

        The task's ``Behavior.energy`` and :meth:`home` from its end. With
        ``learnt`` (a task it may take, not one it holds) also the time L-ALLIANCE
        has learnt such tasks take beyond their estimates (the factor mean + 2
        spread of actual / estimated, at least 1: waits for teammates, mostly) as
        standing time at idle power, on the task and on the way home, but never so
        much that a task that fits a full battery would not.
        """
        now = self.node.time
        known = self._needs.get((task_id, learnt))
        if known is not None and now - known[0] < RECHECK:
            return known[1]
        node = self.node
        task, behavior, model = node.tasks[task_id], node.behaviors[task_id], node.model
        points = [p for _, p in task_points(task)]
        end = points[-1] if points else node.pose
        way = min(self._ways(end), default=(math.inf, 0.0, ""))
        total = float(behavior.energy(task, node.pose, model)) + way[0] + self._queue_wait()
        factor = node.alliance.performance.factor(node.estimates.kind(node.id, task_id))
        if learnt and factor > 1.0 and math.isfinite(total):
            seconds = max(float(behavior.estimate(task, node.pose, model)), 0.0) + way[1]
            standing = model.power.idle_power * seconds  # J per unit of the factor
            full = (1.0 - self.spec.reserve) * self.charge.capacity
            if standing > 0.0:
                factor = min(factor, max(1.0, 1.0 + (full - total) / standing))
                total += (factor - 1.0) * standing
        self._needs[task_id, learnt] = (now, total)
        return total

    def home(self, point: Any) -> float:
        """Joules from ``point`` to the nearest charger it can reach (inf if none).

        The way there with idle power over it, and idle power over one full
        charge's wait (:meth:`_queue_wait`).
        """
        return min((j for j, _, _ in self._ways(point)), default=math.inf) + self._queue_wait()

    def _queue_wait(self) -> float:
        """Idle power over one full charge: the wait for a slot a teammate may hold."""
        return self.node.model.power.idle_power * self.full_charge

    def _ways(self, point: Any) -> list[tuple[float, float, str]]:
        """(joules, seconds, charger) of the way from ``point`` to each charger it reaches.

        The joules are the path's and idle power over its time.
        """
        out, idle = [], self.node.model.power.idle_power
        for cid, c in self.chargers.items():
            if self._blocked(cid):
                continue
            leg = travel(self.node, self.node.model, point, c.at)
            if leg.reached:
                out.append((leg.joules + idle * leg.seconds, leg.seconds, cid))
        return out

    def _blocked(self, charger: str) -> bool:
        """Whether a lost teammate's body (one gone flat, say) stands on every slot of it."""
        traffic = getattr(self.node, "traffic", None)
        lost = [m for m in getattr(traffic, "mates", {}).values() if m.lost]
        if not lost:
            return False
        r = self.node.model.geometry.footprint_radius
        return all(
            any(math.dist(p, m.pose) < r + m.radius for m in lost) for p in self.slots[charger]
        )

    # -- the recharge set ----------------------------------------------------------------
    def select(self, now: float, active: str | None) -> None:
        """After ALLIANCE's update: the recharge set's motivation; start it at theta."""
        ready, self._ready = self._ready, {}
        if self.charge.depleted:
            return  # flat: nothing more to choose
        free = [ok for j, ok in ready.items() if not self.node.alliance.claimants(j, now)]
        self.stranded = bool(free) and not any(free)  # no task it could take now fits
        self.fitting = any(free)  # a task it could take now fits
        if self.recharging:
            return
        level, spec = self.charge.level, self.spec
        if self.policy == THRESHOLD:
            go = active is None and level < THRESHOLD_CHARGE
        else:
            if level < spec.recharge_to - BAND * (spec.recharge_to - spec.reserve):
                self._topped = False  # drawn well below recharge_to since: charging helps again
            stranded = active is None and self.stranded
            feedback = (level < spec.recharge_to or stranded) and not self._topped
            go = self.motivation.update(now, level, stranded, feedback, active is not None)
            go = go and active is None
        if go and not self._start(now):
            self.motivation.reset()

    def _start(self, now: float) -> bool:
        """Claim the best charger and start the recharge behaviour; False if none is reachable."""
        charger = self._choose(now)
        if charger is None:
            if not self._said_low:
                self._said_low = True
                self.node.emit("no_charger", charge=self.charge.level)
            return False
        self.book.claim(charger, now, self.charge.level)
        self.recharging, self._looked = True, now
        self.node.emit("recharge", charger=charger, charge=self.charge.level)
        self.behavior.start(None, 0.0)  # type: ignore[arg-type]
        return True

    def _choose(self, now: float) -> str | None:
        """The charger cheapest to reach and wait at: the way, and idle power over the queue.

        The queue ahead is the teammates that claim it beyond its free slots, each a
        full charge; chargers it can reach on what it has left come first.
        """
        idle, have = self.node.model.power.idle_power, self.charge.joules
        options = []
        for joules, _, cid in self._ways(self.node.pose):
            ahead = max(0, -self.book.free(cid, now) + 1)  # 0 while a slot is free
            wait = ahead * self.full_charge / self.chargers[cid].slots
            shunned = now < self._shun.get(cid, -math.inf)  # it could not get there lately
            options.append((shunned, joules > have, joules + idle * wait, cid))
        return min(options)[3] if options else None

    def _unstick(self, now: float) -> None:
        """On its way to a charger but no nearer for :data:`STUCK` s: try the next best one.

        Robots jammed round a charger can hold each other up for minutes, on a
        battery that may not last them; this one shuns the charger for a while.
        """
        goal, mine = self.goal(), self.book.mine
        if goal is None or goal[0] == "leave" or mine is None or self.plugged:
            self._best = (math.inf, now, None)
            return
        d = math.dist(self.node.pose[:2], goal[1])
        if goal[1] != self._best[2]:  # a new goal: judged from here
            self._best = (d, now, goal[1])
        elif d < self._best[0] - 0.5 or d <= self.node.model.geometry.footprint_radius:
            self._best = (min(d, self._best[0]), now, goal[1])
        elif now - self._best[1] > STUCK:
            self._shun[mine] = now + 4 * STUCK
            other = self._choose(now)
            self._best = (math.inf, now, None)
            if other is not None and other != mine:
                self.book.claim(other, now, self.charge.level)
                self.node.emit("recharge", charger=other, charge=self.charge.level, stuck=mine)

    def step(self, h: float) -> None:
        """One control step of the recharge behaviour."""
        now = self.node.time
        mine = self.book.mine
        if mine is not None:
            self.book.claim(mine, now, self.charge.level)  # still claimed, as of now
            self._unstick(now)
            mine = self.book.mine
        if mine is not None and self.book.my_slot(now) is None and now - self._looked >= RECHOOSE:
            self._looked = now
            better = self._choose(now)
            if better is not None and better != mine and self.book.free(better, now) > 0:
                self.book.claim(better, now, self.charge.level)
                self.node.emit("recharge", charger=better, charge=self.charge.level)
        result = self.behavior.step(h)
        if result.status is not Status.RUNNING:
            self._finish(result.status is Status.SUCCESS)

    def _finish(self, charged: bool) -> None:
        self.behavior.stop()
        if self._leave is None:  # it never charged: it gives its claim up now
            self.node.emit("recharge_failed", charger=self.book.mine, charge=self.charge.level)
            self.book.claim(None, self.node.time)
        self._topped = charged or self._leave is not None  # "stranded" alone: only below
        self.recharging, self.plugged, self._leave = False, None, None  # recharge_to again
        self.motivation.reset()
        self._needs.clear()  # estimated on the old charge and place: estimate again
        self.node.drive(0.0, 0.0)

    def charged(self) -> bool:
        """Charged at its slot: the slot goes to the next robot; whether it must drive off it.

        With a task that fits it leaves for that task; with none it drives off the
        slot to beside the charger, so that no robot parks on a slot.
        """
        charger = self.book.mine
        assert charger is not None
        self.node.emit("charged", charger=charger, charge=self.charge.level)
        self._leave = charger, self._waiting_point(charger)
        self.book.claim(None, self.node.time)
        self.plugged = None
        return not self.fitting

    # -- what the recharge behaviour asks ------------------------------------------------
    def goal(self) -> tuple[str, tuple[float, float]] | None:
        """Where to go now: ("slot", point) once it holds a slot, else ("wait", near it).

        Charged, ("leave", a point beside the charger), so no robot parks on a slot.
        """
        if self._leave is not None:
            return "leave", self._leave[1]
        mine = self.book.mine
        if mine is None:
            return None
        slot = self.book.my_slot(self.node.time)
        if slot is not None:
            return "slot", self.slots[mine][slot]
        if self._wait is None or self._wait[0] != mine:
            self._wait = mine, self._waiting_point(mine)
        return "wait", self._wait[1]

    def _waiting_point(self, charger: str) -> tuple[float, float]:
        """Beside the charger's slots, on the side it comes from, off any slot (chosen once)."""
        c = self.chargers[charger]
        ring = 0.0 if c.slots == 1 else self.spacing / (2.0 * math.sin(math.pi / c.slots))
        own = self.node.model
        other = ring + self.spacing - own.geometry.footprint_radius - own.safety.separation
        x, y = self.node.standoff(c.at, max(other, 0.0))
        return float(x), float(y)

    def plug(self) -> None:
        """Standing at its slot: charging from now."""
        if self.plugged is None:
            mine = self.book.mine
            slot = self.book.my_slot(self.node.time)
            self.plugged = f"{mine}/{slot}"
            self.charge.charges += 1
            self.node.emit("charging", charger=mine, slot=slot, charge=self.charge.level)

    def unplug(self) -> None:
        """Left its slot (or lost it)."""
        self.plugged = None

    def done(self) -> bool:
        """Charged: full, or at ``recharge_to`` with a task that fits (see ``stranded``)."""
        level = self.charge.level
        if level >= FULL:
            return True
        if level < self.spec.recharge_to:
            return False
        return self.policy == THRESHOLD or not self.stranded

    # -- the bus -------------------------------------------------------------------------
    def hear(self, a: Activity) -> None:
        """A teammate's activity: its charger claim and charge."""
        self.book.hear(a.robot, a.t, a.charger, a.slot, 1.0 if a.charge is None else a.charge)

    def lost(self, robot: str) -> None:
        """A teammate is gone, and its claim."""
        self.book.lost(robot)

    def activity(self) -> dict[str, Any]:
        """The charger fields of this robot's activity."""
        mine = self.book.mine
        slot = self.book.my_slot(self.node.time) if mine is not None else None
        self._said = (mine, slot)
        return dict(charger=mine, slot=slot, charge=self.charge.level)

    def news(self) -> bool:
        """Whether its claim changed since the last activity (then it broadcasts at once)."""
        mine = self.book.mine
        slot = self.book.my_slot(self.node.time) if mine is not None else None
        return (mine, slot) != self._said

    @property
    def behavior_name(self) -> str | None:
        """``recharge`` while it recharges (the activity's behaviour), else None."""
        return RECHARGE if self.recharging else None
