"""The recharge behaviour set of a robot with a battery, and the team's charger claims, as logic.

Every robot with a ``[battery]`` has one more behaviour set than its tasks give
it: ``recharge``. Its motivation follows ALLIANCE's formula with an impatience
that grows as the charge falls::

    m_R(t) = [m_R(t - dt) + delta_R(t) * dt] * sensory_feedback_R * activity_suppression_R

    delta_R = delta_fast * max(need, stranded)
    need    = max(0, (recharge_to - charge) / (recharge_to - reserve))

``need`` is 0 at ``recharge_to`` and 1 at ``reserve``; ``stranded`` is 1 while the
robot holds no task and every task it could take now (ready, and claimed by no
teammate) is refused for energy (its estimate and the way from its end to the
nearest charger do not fit in the charge above ``reserve``), else 0. Sensory
feedback is 1 while the charge is below ``recharge_to`` or the robot is
stranded, unless it charged and its charge has not fallen a quarter of the way
from ``recharge_to`` to ``reserve`` since (so that a robot that charged does not
go again and again for a sip, nor while nothing fits yet), and a charger can be
reached; activity suppression zeroes ``m_R`` while a task set is active, and the task
sets' feedback is 0 while ``recharge`` is. The set activates when
``m_R >= theta`` and no task set is active; ``theta`` and ``delta_fast`` are the
mission's ``[alliance]`` defaults. So an idle robot races its free tasks
(which rise at ``delta_fast``) with the impatience ``delta_fast * need``: above
its reserve a free task that fits wins and the robot recharges when nothing
fits, or while it waits for claimed tasks (``delta_slow``) once ``need`` exceeds
``delta_slow / delta_fast``.

Chargers are claimed like tasks (:class:`ChargerBook`): a robot that heads for a
charger names it in its activity broadcasts (``Activity.charger``, with its
``charge``). A charger's claimants rank: first those that hold a slot already
(announced in ``Activity.slot``; they keep it), then the others by charge, the
lowest first (a robot nearly flat does not wait behind one with plenty), then
by when their claim began, then robot id (the rule ALLIANCE settles
simultaneous claims by). The first ``slots`` hold its slots and the rest queue;
a new holder takes the lowest free slot. Everyone ranks from the same
broadcasts, so in lockstep time two robots never head for the same slot.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import dataclass

from cams.config.robot_model import Battery

ENV = "CAMS_RECHARGE"  # benchmarks only: "threshold" is the peer policy (below)
FEASIBLE, THRESHOLD = "feasible", "threshold"
THRESHOLD_CHARGE = 0.2  # Open-RMF's default recharge_threshold


def recharge_policy() -> str:
    """``feasible`` (CAMS: energy-feasible choice) or ``threshold`` (``CAMS_RECHARGE``).

    ``threshold`` is the benchmark's peer: no task is refused for energy; below a
    charge of 0.2 the robot lets its task go and recharges (Open-RMF's rule).
    """
    text = os.environ.get(ENV, "").strip().lower() or FEASIBLE
    if text not in (FEASIBLE, THRESHOLD):
        raise ValueError(f"{ENV}={text!r}: expected {FEASIBLE} or {THRESHOLD} (or unset)")
    return text


def need(level: float, battery: Battery) -> float:
    """How badly the battery wants charging: 0 at ``recharge_to``, 1 at ``reserve``."""
    span = battery.recharge_to - battery.reserve
    return max(0.0, (battery.recharge_to - level) / span)


def recharge_impatience(level: float, battery: Battery, delta_fast: float, stranded: bool) -> float:
    """delta_R of the module docstring (motivation per second)."""
    return delta_fast * max(need(level, battery), 1.0 if stranded else 0.0)


class RechargeSet:
    """The motivation m_R of one robot's ``recharge`` set (the module docstring's formula)."""

    def __init__(self, theta: float, delta_fast: float, battery: Battery):
        self.theta, self.delta_fast, self.battery = theta, delta_fast, battery
        self.m = 0.0
        self._now: float | None = None

    def update(
        self, now: float, level: float, stranded: bool, feedback: bool, suppressed: bool
    ) -> bool:
        """One tick: the new m_R; whether it reached theta."""
        dt = 0.0 if self._now is None else max(now - self._now, 0.0)
        self._now = now
        if not feedback or suppressed:
            self.m = 0.0
            return False
        self.m += recharge_impatience(level, self.battery, self.delta_fast, stranded) * dt
        return self.m >= self.theta

    def reset(self) -> None:
        """The set ran (or was refused): motivation back to 0."""
        self.m = 0.0


@dataclass
class _Claim:
    charger: str
    since: float  # when the continuous claim began
    heard: float  # its last activity
    slot: int | None  # the slot it announced, if it holds one
    charge: float = 1.0  # its state of charge, as last heard


class ChargerBook:
    """Who claims which charger, ranked; which slot each holder has.

    Args:
        robot_id: this robot (its own claim is set with :meth:`claim`).
        slots: charger id → its number of slots.
        stale: seconds after which a claimant not heard from counts no more.
    """

    def __init__(self, robot_id: str, slots: Mapping[str, int], stale: float):
        self.robot_id, self.slots, self.stale = robot_id, dict(slots), stale
        self.claims: dict[str, _Claim] = {}

    def hear(
        self, robot: str, t: float, charger: str | None, slot: int | None, charge: float = 1.0
    ) -> None:
        """A teammate's activity at ``t``: the charger it names (None: none), its charge."""
        if robot == self.robot_id:
            return
        old = self.claims.get(robot)
        if old is not None and t < old.heard:
            return
        if charger is None or charger not in self.slots:
            self.claims.pop(robot, None)
            return
        since = old.since if old is not None and old.charger == charger else t
        self.claims[robot] = _Claim(charger, since, t, slot, charge)

    def lost(self, robot: str) -> None:
        """A teammate is gone: its claim with it."""
        if robot != self.robot_id:
            self.claims.pop(robot, None)

    def claim(self, charger: str | None, now: float, charge: float = 1.0) -> None:
        """This robot claims ``charger`` from ``now`` at ``charge`` (None: lets its claim go)."""
        old = self.claims.get(self.robot_id)
        if charger is None:
            self.claims.pop(self.robot_id, None)
        elif old is None or old.charger != charger:
            self.claims[self.robot_id] = _Claim(charger, now, now, None, charge)
        else:
            old.heard, old.charge = now, charge

    @property
    def mine(self) -> str | None:
        """The charger this robot claims, if any."""
        own = self.claims.get(self.robot_id)
        return own.charger if own is not None else None

    def queue(self, charger: str, now: float) -> list[str]:
        """The live claimants of ``charger``, best first (see the module docstring)."""
        slots = self.slots[charger]
        live = [
            (0, 0.0, c.since, r) if c.slot is not None and 0 <= c.slot < slots
            else (1, c.charge, c.since, r)
            for r, c in self.claims.items()
            if c.charger == charger and (r == self.robot_id or now - c.heard <= self.stale)
        ]  # fmt: skip
        return [key[-1] for key in sorted(live)]

    def assignment(self, charger: str, now: float) -> dict[str, int]:
        """Slot of each claimant that holds one (the first ``slots`` of the queue).

        A holder keeps the slot it announced if no better-ranked holder announced
        it too; the others take the lowest free slots, in rank order.
        """
        holders = self.queue(charger, now)[: self.slots[charger]]
        taken: dict[str, int] = {}
        used: set[int] = set()
        for r in holders:
            s = self.claims[r].slot
            if s is not None and 0 <= s < self.slots[charger] and s not in used:
                taken[r] = s
                used.add(s)
        free = (s for s in range(self.slots[charger]) if s not in used)
        for r in holders:
            if r not in taken:
                taken[r] = next(free)
        return taken

    def my_slot(self, now: float) -> int | None:
        """This robot's slot at the charger it claims; None while it queues (or claims none)."""
        mine = self.mine
        if mine is None:
            return None
        slot = self.assignment(mine, now).get(self.robot_id)
        if slot is not None:
            self.claims[self.robot_id].slot = slot
        return slot

    def free(self, charger: str, now: float) -> int:
        """Slots of ``charger`` no teammate holds or queues for (this robot not counted)."""
        others = [r for r in self.queue(charger, now) if r != self.robot_id]
        return self.slots[charger] - len(others)
