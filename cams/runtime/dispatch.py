"""Tasks added to a running mission, validated as ``cams run`` validates a mission's own.

:func:`cams.config.dispatch.with_tasks` checks the added tables as a mission file's
(behaviours, typed ``params``, dependencies, ids, points on the terrain); mission
control then checks them as ``cams run`` does before a mission starts: every point
free and reachable on the prior map for a robot that may do the task
(:func:`cams.world.feasibility.check_feasible`), and, with chargers, within one
battery (:func:`cams.team.reach.check_energy`). Robots trust what control accepted
(``control/tasks``) and only type it (:func:`cams.config.dispatch.with_tasks`).
"""

from __future__ import annotations

from cams.config.dispatch import renumber, with_tasks
from cams.config.mission import Mission
from cams.config.schema import ValidationError
from cams.net.messages import MAX_TEXT
from cams.team.reach import check_energy
from cams.world.feasibility import check_feasible

SOURCE = "control/add"  # where a refusal says the problem is


def admit_tasks(mission: Mission, text: str) -> tuple[Mission, list[str]]:
    """The mission with ``text``'s ``[[tasks]]`` added, and their ids; ValidationError if not."""
    merged, ids = with_tasks(mission, text, SOURCE)
    try:
        check_feasible(merged)
        check_energy(merged)
    except ValidationError as exc:
        known = [t.id for t in mission.tasks]
        raise ValidationError(renumber(exc.problems, str(mission.path), known, SOURCE)) from None
    return merged, ids


def said(problems: list[str]) -> str:
    """Problems as one reply's reason (at most :data:`MAX_TEXT` characters)."""
    text = "; ".join(problems)
    if len(text) <= MAX_TEXT:
        return text
    more = f" ... ({len(problems)} problems)"
    return text[: MAX_TEXT - len(more)] + more
