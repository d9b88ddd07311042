"""Task priorities in ALLIANCE, and behaviour sets added while a mission runs.

A task's ``priority`` (an integer, default 0, higher first; the operator may change
it at run time) enters ALLIANCE twice:

* **Across the team, sooner.** The fast impatience rate of a set nobody is fairly on,
  ``delta_fast``, is multiplied by ``URGENCY ** priority`` (priority clamped to
  ``±RANGE``): each step of priority halves the time the set's motivation takes to reach
  ``theta``, on every robot that may do it, so the most idle robot takes it up that much
  sooner. The slow rate (a teammate fairly on the task) is left alone: a claim's
  patience ``phi`` is not cut short by a priority, so a high-priority task is no more
  often taken over from a teammate doing it well.
* **On one robot, first.** When several sets reach ``theta`` at once, only those of the
  highest priority compete (by L-ALLIANCE's shortest own estimate, or the motivation
  furthest over ``theta``).

A robot that already runs a set is not interrupted by a higher-priority one (activity
suppression holds, as in Parker's ALLIANCE): priority orders what is taken up next.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import TYPE_CHECKING, Any, Self

if TYPE_CHECKING:
    from cams.config.alliance import AllianceParams

URGENCY = 2.0  # how much faster a set's fast impatience is per step of priority
RANGE = 8  # priorities beyond ±RANGE still rank first, but speed up no more


class Priorities:
    """The priority part of :class:`cams.team.alliance.Alliance` (a mixin of it)."""

    sets: dict[str, AllianceParams]
    _m: dict[str, float]
    _fastest: float
    priority: dict[str, int]

    def prioritised(self, tasks: Iterable[Any]) -> Self:
        """Take the priorities of those of ``tasks`` (mission tasks) that are sets."""
        self.priority = {t.id: t.priority for t in tasks if t.id in self.sets}
        return self

    def urgency(self, task: str) -> float:
        """The factor on ``task``'s fast impatience rate: ``URGENCY ** priority``."""
        return URGENCY ** max(-RANGE, min(RANGE, self.priority.get(task, 0)))

    def first(self, ready: Iterable[str]) -> list[str]:
        """The ready sets of the highest priority among ``ready`` (in set order)."""
        ready = list(ready)
        top = max((self.priority.get(j, 0) for j in ready), default=0)
        return [j for j in ready if self.priority.get(j, 0) == top]

    def add_set(self, task: str, params: AllianceParams, priority: int = 0) -> None:
        """A behaviour set for a task added while the mission runs; motivation from 0."""
        if task in self.sets:
            return
        self.sets[task] = params
        self._m[task] = 0.0
        self.priority[task] = priority
        self._fastest = max(self._fastest, params.rho)
