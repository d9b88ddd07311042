"""Fail fast: unfinished tasks no robot left in the lockstep can run, or can start.

ALLIANCE reassigns a task only among robots that list its behaviour. When the
last of them is lost, waiting for the time limit only hides the cause, so
mission control gives them ``[mission] stranded_grace`` simulated seconds to
come back and then ends the mission naming the tasks, the behaviours and when
the last capable robot was lost. Likewise a task that every live robot that may
do it has said it cannot start (a ``blocked`` event, :mod:`cams.runtime.blocked`)
for the grace ends the mission, naming each robot's reason.
"""

from __future__ import annotations

from cams.config.mission import Mission
from cams.runtime.ledger import RobotEntry, TaskLedger


def stranded(
    mission: Mission, robots: dict[str, RobotEntry], ledger: TaskLedger, t: float
) -> str | None:
    """Why the mission cannot finish, once tasks were stranded for the grace; else None."""
    grace = mission.file.mission.stranded_grace
    lost: dict[str, tuple[float, str]] = {}  # task -> (when, robot) its last capable one left
    for task in mission.tasks:
        if ledger.tasks[task.id].done or task.id in ledger.ended:
            continue
        capable = [robots[r.id] for r in mission.robots if task.behavior in r.behaviors]
        if any(r.member for r in capable):
            continue
        when = max((r.lost_at or 0.0, r.id) for r in capable)
        if t - when[0] < grace - 1e-9:
            continue  # one of them may yet come back
        lost[task.id] = when
    if not lost:
        return _blocked(mission, robots, ledger, t)
    tasks = ", ".join(f"{tid} ({ledger.tasks[tid].behavior})" for tid in lost)
    behaviors = ", ".join(sorted({ledger.tasks[tid].behavior for tid in lost}))
    at, robot = max(lost.values())
    return (
        f"stranded tasks {tasks}: no live robot can run {behaviors} since {robot} "
        f"was lost at t={at:.1f} s; none came back within {grace:g} s"
    )


def _blocked(
    mission: Mission, robots: dict[str, RobotEntry], ledger: TaskLedger, t: float
) -> str | None:
    """Why the mission cannot finish: a task blocked on every live capable robot for the grace."""
    grace = mission.file.mission.stranded_grace
    for task in mission.tasks:
        if ledger.tasks[task.id].done or task.id in ledger.ended:
            continue
        live = [robots[r.id] for r in mission.robots if task.behavior in r.behaviors]
        live = [r for r in live if r.member]
        if not live or not all(task.id in r.blocked for r in live):
            continue
        since = max(r.blocked[task.id][0] for r in live)
        if t - since < grace - 1e-9:
            continue
        why = "; ".join(f"{r.id}: {r.blocked[task.id][1]}" for r in live)
        return (
            f"stranded task {task.id} ({task.behavior}): no live robot that may do it can "
            f"start it, since t={since:.1f} s and for {grace:g} s ({why})"
        )
    return None
