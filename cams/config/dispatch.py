"""Tasks added to a running mission (``cams task add``): validated as the mission's own are.

The added ``[[tasks]]`` tables (TOML text, mission-file syntax) are appended to the
mission file's tables as read (:attr:`cams.config.mission.Mission.table`) and the
whole is validated again by the very rules of :func:`cams.config.mission.load_mission`:
behaviours and their typed ``params``, dependencies (on tasks already in the mission
too), unique ids, points on the terrain. Tasks added before are part of the mission
by then, so an id is unique across every addition. A problem names the added file's
own table (``tasks[0].goal: ...``), not its place in the merged list.
"""

from __future__ import annotations

import re
from collections.abc import Sequence

from cams.config.mission import Mission, Zone, validate_table
from cams.config.mission_checks import check_zone
from cams.config.schema import Problems, ValidationError, parse_toml
from cams.config.tasks import off_terrain

_PLACE = re.compile(r"\btasks\[(\d+)\]")


def with_tasks(mission: Mission, text: str, source: str) -> tuple[Mission, list[str]]:
    """The mission with the tasks of ``text`` added, and their ids.

    Raises ValidationError whose lines read ``SOURCE: tasks[i].key: what``.
    """
    problems = Problems(source)
    added = parse_toml(text, problems)
    if added is not None:
        for key in added:
            if key != "tasks":
                problems.add(key, "unknown key (expected only [[tasks]] tables)")
        tables = added.get("tasks")
        if not isinstance(tables, list) or not tables:
            problems.add("tasks", "expected one or more [[tasks]] tables")
    problems.raise_if_any()
    assert added is not None
    known = list(mission.table.get("tasks") or [])
    table = {**mission.table, "tasks": known + list(added["tasks"])}
    try:
        merged = validate_table(mission.path, table, Problems(mission.path))
    except ValidationError as exc:
        ids = [str(t.get("id")) if isinstance(t, dict) else "?" for t in known]
        raise ValidationError(renumber(exc.problems, str(mission.path), ids, source)) from None
    return merged, [t.id for t in merged.tasks[len(known) :]]


def renumber(lines: list[str], prefix: str, known: list[str], source: str) -> list[str]:
    """Problems of the merged mission (``PREFIX: tasks[k]...``) as the added file's own.

    ``known`` are the ids of the tasks the mission had: one of them is named by its id.
    """
    first = len(known)

    def shift(match: re.Match[str]) -> str:
        k = int(match.group(1))
        return f"tasks[{k - first}]" if k >= first else f"the mission's task {known[k]!r}"

    return [f"{source}: {_PLACE.sub(shift, line.removeprefix(f'{prefix}: '))}" for line in lines]


def closed_zone(
    mission: Mission, zone: str, points: Sequence[Sequence[float]], source: str
) -> Zone:
    """The polygon ``points`` as a zone closed at run time; ValidationError if it cannot be."""
    problems = Problems(source)
    taken = {z.id for z in mission.file.prohibited + mission.file.hidden_obstacles}
    if zone in taken:
        problems.add("zone.id", f"expected a new zone id, found {zone!r} (the mission file has it)")
    shaped = Zone(id=zone, shape="polygon", points=[tuple(p) for p in points])
    check_zone(shaped, "zone", mission.extent, problems)
    for i, point in enumerate(points):
        if text := off_terrain(tuple(point), mission.extent, "point"):
            problems.add(f"zone.points[{i}]", text)
    problems.raise_if_any()
    return shaped
