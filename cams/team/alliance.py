"""ALLIANCE (Parker 1998): the motivation engine of one robot, as pure logic.

One :class:`Alliance` per robot. It is told the time, the teammates' activity
broadcasts it has heard and its own sensory feedback, and it answers which
behaviour set is active. It has no clock and no transport inside, so a test can
drive it tick by tick and a robot node can drive it from the bus.

A behaviour set ``j`` is one mission task the robot may do; its parameters are
``mission.alliance[robot][task.behavior]``. At every update, for every set::

    m_j(t) = [m_j(t-1) + impatience_j(t) * dt] * sensory_feedback_j(t)
             * activity_suppression_j(t) * impatience_reset_j(t) * acquiescence_j(t)

with ``m_j(0) = 0``; a set activates when ``m_j >= theta`` and no other is
active. Rates ``delta_slow`` and ``delta_fast`` are motivation per second, so
the answer does not depend on the tick length.

- impatience: ``delta_slow`` while some teammate has been heard claiming ``j``
  within ``tau`` and its current claim is younger than ``phi``; ``delta_fast``
  otherwise (nobody on it, the claimant is silent or lost, or it took too long).
- impatience_reset: 0 at the first update after a teammate is first ever heard
  claiming ``j`` (Parker's ``comm_received(i, k, j, 0, t - dt) = 0``).
- activity_suppression: 0 while another set of this robot is active.
- acquiescence (active set only): 0 when it has been active longer than ``psi``
  while a live teammate claims the same task (yield), or longer than ``lambda``
  (give up); 1 otherwise.

Simultaneous claims: Parker's factors assume claims are heard in order. When
two robots claim a task at the same instant (identical robots in lockstep
simulated time), the literal factors would make both drop it on the first
claim, and both yield it after ``psi``, forever in step. So the active set's
reset applies only to a teammate's claim that precedes ours, and at ``psi`` a
robot does not yield to a claim exactly as old as its own from a higher robot
id: the earlier claim keeps the task, then the lower id. Any other case is
Parker's formula unchanged.
- sensory_feedback: the caller's boolean per set (the behaviour's ``applicable``).

A teammate's claim is "continuous" while its broadcasts about the same task
arrive less than ``tau`` apart; a change of task, a silence longer than ``tau``
or :meth:`Alliance.lost` (liveliness) ends it. Broadcasts carry the claimed
task's progress, and every robot keeps the best progress heard per task, so a
robot taking a task over resumes it.

L-ALLIANCE (``adaptive = true``, the default, with an :class:`Estimator`): a
teammate's claim of ``j`` earns ``phi_j = max(phi, tolerance * estimate)``,
where the estimate is this robot's own of the *teammate's* time (its model, its
pose when the claim began), scaled by the learned ratio of actual to estimated
time (:mod:`cams.team.learning`); a claim whose progress has not moved for
``stall_time`` (default ``tolerance * estimate``, so that a task whose progress
only moves at its end is never cut short) loses that benefit: where the
mission's constant ``phi`` is the larger, a stalled claimant is taken over at
its estimate's tolerance instead of at ``phi``. While a claim is within its
phi the slow rate is ``min(delta_slow, theta / phi_j)`` (Parker's L-ALLIANCE
rule), so that motivation cannot reach theta before phi_j runs out however
long the task. The robot's own ``lambda = max(lambda, tolerance * own estimate)``.
Among ready sets of the highest priority (:mod:`cams.team.priority`) the shortest own estimate wins.
Every completed claim (:meth:`Alliance.completed`) adds a learning sample. Without
an estimator or with ``adaptive = false`` the factors are Parker's as written above.
"""

from __future__ import annotations

import math
from collections.abc import Container, Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, NamedTuple, Protocol

from cams.config.alliance import AllianceParams
from cams.team.learning import Performance
from cams.team.priority import Priorities

if TYPE_CHECKING:
    from cams.config.mission import Mission

#: Event kinds of :class:`AllianceEvent`, for the robot node's ``robot/<id>/event``.
ACTIVATE, TAKEOVER, RELEASED, YIELD = "activate", "takeover", "released", "yield"
GIVE_UP, RESET = "give_up", "reset"
ESTIMATE = "estimate"  # L-ALLIANCE: a claim's estimate and the phi (or own lambda) it earns
_SAME_TIME = 1e-9  # s; claims this close count as simultaneous


@dataclass(frozen=True)
class TeammateActivity:
    """One activity broadcast (``robot/<id>/activity``), at rate rho.

    Attributes:
        robot: sender's id.
        time: sender's simulated time when it was made.
        task: the task of the sender's active set, or None when idle.
        progress: 0..1, the sender's best-known progress of ``task`` (0 when idle).
        motivations: the sender's motivation per behaviour set (task id), for
            figures and monitors; receivers' formula does not use it.
        done: tasks the sender knows to be finished, so that completion spreads
            even after the finisher's set went idle.
    """

    robot: str
    time: float
    task: str | None
    progress: float = 0.0
    motivations: dict[str, float] = field(default_factory=dict)
    done: tuple[str, ...] = ()


@dataclass(frozen=True)
class AllianceEvent:
    """A change of the active set, or an estimate: ``kind`` is one of the event kinds above.

    ``data`` carries an ``estimate`` event's numbers: the claimant ``robot``,
    ``estimate`` (s, as made), learned ``factor`` and the ``phi`` (a teammate's
    claim) or ``lambda`` (own) it gives.
    """

    time: float
    kind: str
    task: str
    detail: str = ""
    data: dict[str, float | str] = field(default_factory=dict)


class _Claim(NamedTuple):
    """What one teammate was last heard doing (a tuple: one is made per activity heard)."""

    task: str | None
    since: float  # start of its current continuous claim
    heard: float  # time of its last message
    progress: float = 0.0  # the claim's progress last heard
    moved: float = 0.0  # when that progress last rose (the claim's start at first)


class Estimator(Protocol):
    """What the engine asks about task times (the robot node answers from behaviours)."""

    def estimate(self, robot: str, task: str, since: float) -> float | None:
        """Seconds ``robot`` should take to finish ``task`` from where it was at ``since``."""

    def kind(self, robot: str, task: str) -> str:
        """The learning key of that pair: ``"<model>/<behaviour>"``."""


class Alliance(Priorities):
    """The ALLIANCE motivation engine of one robot (see the module docstring).

    Args:
        robot_id: this robot's id; its own broadcasts are ignored by :meth:`hear`.
        sets: behaviour sets, task id → parameters, in priority order for ties.
    """

    def __init__(
        self,
        robot_id: str,
        sets: Mapping[str, AllianceParams],
        estimator: Estimator | None = None,
        performance: Performance | None = None,
    ):
        self.robot_id = robot_id
        self.sets: dict[str, AllianceParams] = dict(sets)
        self.active: str | None = None
        self.active_since: float | None = None
        self.gave_up: set[str] = set()
        self.priority: dict[str, int] = {}  # task -> its priority (cams.team.priority)
        self._m = dict.fromkeys(self.sets, 0.0)
        # broadcast rate while idle (a spare with no set: the default rate)
        self._fastest = max((p.rho for p in self.sets.values()), default=AllianceParams().rho)
        self._teammates: dict[str, _Claim] = {}
        self._claimants: dict[str, list[str]] = {}  # task -> its claimants, in _teammates order
        self._first_heard: set[tuple[str, str]] = set()
        self._pending_reset: dict[str, set[str]] = {}  # task -> teammates' first claims
        self._progress: dict[str, float] = {}
        self._now: float | None = None
        self._last_broadcast: float | None = None
        self._broadcast_task: str | None = None
        self._events: list[AllianceEvent] = []
        self.estimator = estimator
        self.performance = performance if performance is not None else Performance()
        self._estimates: dict[tuple[str, str, float], float | None] = {}
        self._completed: set[str] = set()

    @classmethod
    def from_mission(
        cls,
        mission: Mission,
        robot_id: str,
        estimator: Estimator | None = None,
        performance: Performance | None = None,
    ) -> Alliance:
        """The engine of one mission robot: a set per task whose behaviour it lists."""
        robot = mission.robot(robot_id)
        params = mission.alliance[robot_id]
        sets = {t.id: params[t.behavior] for t in mission.tasks if t.behavior in robot.behaviors}
        if not sets and not robot.spare and mission.file.mission.end != "open":  # check_idle
            raise ValueError(
                f"mission {mission.id}: robot {robot_id!r} can do none of the tasks "
                f"(its behaviours: {', '.join(robot.behaviors)})"
            )
        return cls(robot_id, sets, estimator, performance).prioritised(mission.tasks)

    @property
    def motivation(self) -> dict[str, float]:
        """Current motivation per behaviour set (a copy)."""
        return dict(self._m)

    def progress(self, task_id: str) -> float:
        """Best-known progress 0..1 of any task: own records and teammates' broadcasts."""
        return self._progress.get(task_id, 0.0)

    def record_progress(self, task_id: str, progress: float) -> None:
        """Note known progress of a task: own work, or a teammate's progress message.

        Progress never goes back: the best value is kept.
        """
        self._note_progress(task_id, progress, self.robot_id)

    def hear(self, activity: TeammateActivity) -> None:
        """Take in a teammate's activity broadcast (own and stale ones are ignored)."""
        k = activity.robot
        if k == self.robot_id:
            return
        claim = self._teammates.get(k)
        if claim is not None and activity.time < claim.heard:
            return  # older than what we know (or than its liveliness loss)
        task = activity.task
        if task is not None:
            self._note_progress(task, activity.progress, k)
        for finished in activity.done:
            self._progress[finished] = 1.0
        tau = self.sets[task].tau if task in self.sets else math.inf
        continuing = (
            claim is not None
            and task is not None
            and claim.task == task
            and activity.time - claim.heard <= tau
        )
        if continuing and claim is not None:
            moved = claim.moved if activity.progress <= claim.progress else activity.time
            since, progress = claim.since, max(claim.progress, activity.progress)
        else:
            since, moved, progress = activity.time, activity.time, activity.progress
        self._claim(k, _Claim(task, since, activity.time, progress, moved))
        if task is not None and (k, task) not in self._first_heard:
            self._first_heard.add((k, task))
            if task in self.sets:
                self._pending_reset.setdefault(task, set()).add(k)

    def lost(self, robot_id: str, now: float) -> None:
        """A teammate's liveliness token is gone: it counts as failed from ``now``."""
        if robot_id != self.robot_id:
            self._claim(robot_id, _Claim(None, now, now))

    def _claim(self, robot: str, claim: _Claim) -> None:
        """Set a teammate's claim, keeping the index of claimants by task."""
        old = self._teammates.get(robot)
        self._teammates[robot] = claim
        if old is not None and old.task == claim.task:
            return
        if old is not None and old.task is not None:
            self._claimants[old.task].remove(robot)
        if claim.task is not None:
            order = list(self._teammates)  # a new claimant goes where it is in _teammates
            claimants = self._claimants.setdefault(claim.task, [])
            claimants.append(robot)
            claimants.sort(key=order.index)

    def update(
        self, now: float, feedback: Mapping[str, bool], finished: Container[str] = ()
    ) -> str | None:
        """One ALLIANCE tick at time ``now``: apply the formula, return the active task.

        Args:
            now: simulated seconds; never less than at the previous update.
            feedback: sensory feedback, exactly one bool per behaviour set.
            finished: sets whose feedback is False for good (their tasks are done).
        """
        if feedback.keys() != self.sets.keys():  # set-like, no copy: asked every tick
            missing = sorted(set(self.sets) - set(feedback))
            extra = sorted(set(feedback) - set(self.sets))
            raise ValueError(
                f"robot {self.robot_id!r}: sensory feedback must name every "
                f"behaviour set exactly (missing {missing}, unknown {extra})"
            )
        if self._now is not None and now < self._now:
            raise ValueError(
                f"robot {self.robot_id!r}: time went back from {self._now:g} to {now:g}"
            )
        dt = 0.0 if self._now is None else now - self._now
        self._now = now
        resets, self._pending_reset = self._pending_reset, {}

        def rise(j: str) -> tuple[float, str]:  # m_j after this tick, and why it fell to 0
            if not feedback[j]:
                if not self._settled(j):
                    self.impatience(j, now)  # for the estimates it asks: made at this tick
                return 0.0, RELEASED
            m = self._m[j] + self.impatience(j, now) * dt
            if j in resets and (j != self.active or any(self._precedes(k, j) for k in resets[j])):
                return 0.0, RESET
            if j == self.active and (reason := self._acquiescence(j, now)):
                return 0.0, reason
            return m, ""

        # While a set is active the others end at 0 (suppression): each is worked out only
        # if the active set lets go this tick, and asks nothing of its feedback otherwise.
        suppressed: list[str] = []
        for j in self.sets:
            if j != self.active and (j in finished or self.active is not None) and self._settled(j):
                if j in finished:
                    self._m[j] = 0.0  # released, as ever: its impatience would ask nothing
                else:
                    suppressed.append(j)
                continue
            self._m[j], reason = rise(j)
            if j == self.active and reason:
                self._deactivate(now, reason)
                for k in suppressed:  # no longer suppressed: as if worked out in turn
                    self._m[k] = rise(k)[0]
        if self.active is None:
            self._select(now)
        if self.active is not None:  # activity suppression of every other set
            for j in self.sets:
                if j != self.active:
                    self._m[j] = 0.0
        return self.active

    def _settled(self, j: str) -> bool:
        """Whether set ``j``'s impatience would ask no new estimate (so it may come later)."""
        claimants = self._claimants.get(j)
        if not claimants or self.estimator is None or not self.sets[j].adaptive:
            return True
        known, claims = self._estimates, self._teammates
        return all((k, j, claims[k].since) in known for k in claimants)

    def impatience(self, task_id: str, now: float) -> float:
        """Impatience rate of one set: delta_slow while a teammate is fairly on it."""
        p = self.sets[task_id]
        for k in self._claimants.get(task_id, ()):  # a set nobody claims: no loop at all
            claim = self._teammates[k]
            if now - claim.heard > p.tau:
                continue
            phi = self.patience(k, task_id, now)
            if now - claim.since < phi:
                if p.adaptive and self.expected(k, task_id, claim.since) is not None:
                    return min(p.delta_slow, p.theta / phi)  # L-ALLIANCE: theta at phi, no sooner
                return p.delta_slow
        return p.delta_fast * self.urgency(task_id)

    def patience(self, robot: str, task_id: str, now: float) -> float:
        """Phi for ``robot``'s current claim of ``task_id`` (0 once it has stalled)."""
        p = self.sets[task_id]
        claim = self._teammates[robot]
        estimate = self.expected(robot, task_id, claim.since) if p.adaptive else None
        if estimate is None:
            return p.phi
        allowed = p.tolerance * estimate
        stall = p.stall_time if p.stall_time is not None else allowed
        return 0.0 if now - claim.moved > stall else max(p.phi, allowed)

    def expected(self, robot: str, task_id: str, since: float) -> float | None:
        """The estimate of ``robot``'s claim begun at ``since``, scaled by what was learnt.

        Asked once per claim: a claim's estimate is fixed when it begins.
        """
        if self.estimator is None:
            return None
        key = (robot, task_id, since)
        first = key not in self._estimates
        if first:
            self._estimates[key] = self.estimator.estimate(robot, task_id, since)
        raw = self._estimates[key]
        if raw is None:
            return None
        factor = self.performance.factor(self.estimator.kind(robot, task_id))
        if first:
            p = self.sets[task_id]
            name, limit = ("lambda", p.lambda_) if robot == self.robot_id else ("phi", p.phi)
            data = {"robot": robot, "estimate": raw, "factor": factor}
            data[name] = max(limit, p.tolerance * raw * factor)
            self._events.append(AllianceEvent(self._now or since, ESTIMATE, task_id, "", data))
        return raw * factor

    def completed(self, task_id: str, robot: str, t: float) -> float | None:
        """``robot`` finished ``task_id`` at ``t``: one learning sample from its claim.

        Returns the ratio recorded (actual / estimated time), or None when there is
        no claim to learn from, or it was already learnt.
        """
        if self.estimator is None or task_id in self._completed:
            return None
        self._completed.add(task_id)
        if robot == self.robot_id:
            since = self.active_since if self.active == task_id else None
        else:
            claim = self._teammates.get(robot)
            since = claim.since if claim is not None and claim.task == task_id else None
        if since is None:
            return None
        raw = self._estimates.get((robot, task_id, since))
        if raw is None:
            return None
        return self.performance.add(self.estimator.kind(robot, task_id), t - since, raw)

    def claimants(self, task_id: str, now: float) -> list[str]:
        """Teammates heard claiming ``task_id`` within its silence timeout tau."""
        tau = self.sets[task_id].tau if task_id in self.sets else math.inf
        return sorted(
            k for k, c in self._teammates.items() if c.task == task_id and now - c.heard <= tau
        )

    def due_broadcast(self, now: float) -> bool:
        """Whether to broadcast now: every 1/rho seconds, and at once when the set changed.

        rho is the active set's; while idle, the fastest of all sets.
        """
        if self._last_broadcast is None or self.active != self._broadcast_task:
            return True
        active = self.sets.get(self.active or "")
        rho = active.rho if active is not None else self._fastest
        return now - self._last_broadcast >= 1.0 / rho - 1e-9

    def activity(self, now: float) -> TeammateActivity:
        """This robot's activity message at ``now`` (does not count as broadcast)."""
        task, done = self.active, tuple(sorted(j for j, p in self._progress.items() if p >= 1.0))
        progress = self.progress(task) if task is not None else 0.0
        return TeammateActivity(self.robot_id, now, task, progress, self.motivation, done)

    def broadcast(self, now: float) -> TeammateActivity:
        """The activity message to send now; resets the rho timer."""
        self._last_broadcast = now
        self._broadcast_task = self.active
        return self.activity(now)

    def pop_events(self) -> list[AllianceEvent]:
        """Changes of the active set since the last call, oldest first."""
        events, self._events = self._events, []
        return events

    def _note_progress(self, task_id: str, progress: float, source: str) -> None:
        if not 0.0 <= progress <= 1.0 or math.isnan(progress):
            raise ValueError(
                f"robot {source!r}: progress of task {task_id!r} must be in "
                f"[0, 1], got {progress!r}"
            )
        self._progress[task_id] = max(self.progress(task_id), progress)

    def _acquiescence(self, j: str, now: float) -> str:
        """Why the active set ``j`` acquiesces now (YIELD, GIVE_UP), or ""."""
        p = self.sets[j]
        assert self.active_since is not None
        active_for = now - self.active_since
        own = self.expected(self.robot_id, j, self.active_since) if p.adaptive else None
        if active_for > (p.lambda_ if own is None else max(p.lambda_, p.tolerance * own)):
            return GIVE_UP
        tied = {
            k
            for k, c in self._teammates.items()
            if c.task == j and abs(c.since - self.active_since) <= _SAME_TIME
        }
        if active_for > p.psi and any(
            k not in tied or self._precedes(k, j) for k in self.claimants(j, now)
        ):
            return YIELD
        return ""

    def _precedes(self, k: str, j: str) -> bool:
        """Whether teammate ``k``'s claim of our active set ``j`` beats ours.

        The earlier claim wins, and at the same time the lower robot id: the
        tie-break that keeps identical robots in lockstep time from all
        dropping (reset) or all yielding (psi) a task at once.
        """
        claim = self._teammates.get(k)
        if claim is None or claim.task != j or self.active_since is None:
            return False
        if abs(claim.since - self.active_since) <= _SAME_TIME:
            return k < self.robot_id
        return claim.since < self.active_since

    def _deactivate(self, now: float, reason: str) -> None:
        assert self.active is not None
        if reason == GIVE_UP:
            self.gave_up.add(self.active)
        self._events.append(AllianceEvent(now, reason, self.active))
        self.active, self.active_since = None, None

    def _select(self, now: float) -> None:
        """Activate a ready set of the top priority: the shortest estimate, or furthest up."""
        ready = self.first(j for j in self.sets if self._m[j] >= self.sets[j].theta)
        if not ready:
            return
        own = {j: self.expected(self.robot_id, j, now) for j in ready if self.sets[j].adaptive}
        if len(ready) > 1 and len(own) == len(ready) and None not in own.values():
            best = min(ready, key=lambda j: own[j] or 0.0)
        else:
            best = max(ready, key=lambda j: self._m[j] / self.sets[j].theta)
        self.active, self.active_since = best, now
        done = self.progress(best)
        if done > 0.0:
            self._events.append(AllianceEvent(now, TAKEOVER, best, f"resuming at {done:.3f}"))
        else:
            self._events.append(AllianceEvent(now, ACTIVATE, best))
