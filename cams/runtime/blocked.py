"""Why a robot cannot start a task, told to mission control as it changes.

A task whose behaviour's ``applicable`` stays False on every robot that may do
it would only wait out the time limit, naming no cause. So an idle robot looks
at each of its tasks every ALLIANCE tick and says, with a ``blocked`` event,
when one becomes impossible for it for a reason of its own (the behaviour's
:meth:`cams.team.behavior.Behavior.blocked`, or a task this robot failed), and
with ``unblocked`` when that ends. Waiting for the team (a dependency not done,
a haul's spoil not dug yet) is no block. Mission control keeps each robot's
blocks (:class:`cams.runtime.ledger.RobotEntry`) and ends the mission ``failed``
once a task has been blocked for every live robot that may do it for
``[mission] stranded_grace`` (:mod:`cams.runtime.stranded`), naming each reason.
"""

from __future__ import annotations

from typing import Any

BLOCKED, UNBLOCKED = "blocked", "unblocked"
FAILED_HERE = "it failed the task here (see its fault or behavior_error events)"


class Blocks:
    """One robot node's tasks it cannot start, as last told."""

    def __init__(self, node: Any):
        """``node``: the robot node (``active``, ``tasks``, ``behaviors``, ``done``, ``failed``)."""
        self.node = node
        self.told: dict[str, str] = {}  # task -> the reason told

    def look(self) -> None:
        """While idle, find each task's block; tell the changes as events."""
        node = self.node
        if node.active is not None:  # busy: what it cannot start now is not asked
            return
        for tid, task in node.tasks.items():
            reason = self._why(tid, task)
            if reason == self.told.get(tid):
                continue
            if reason is None:
                del self.told[tid]
                node.emit(UNBLOCKED, task=tid)
            else:
                self.told[tid] = reason
                node.emit(BLOCKED, task=tid, reason=reason)

    def _why(self, tid: str, task: Any) -> str | None:
        node = self.node
        if tid in node.done:
            return None
        if tid in node.failed:
            return FAILED_HERE
        try:
            return node.behaviors[tid].blocked(task)
        except Exception as exc:  # a plug-in's bug: a reason too, not a crash
            return f"its blocked() raised {type(exc).__name__}: {exc}"
