"""The dispatch form: a ``[[tasks]]`` table to fill in per behaviour, from its typed parameters.

What ``cams behaviors`` lists of each behaviour the mission's robots run (its task
locations and its ``[tasks.params]``, with their types, defaults and docs) becomes a
TOML template the page puts in its form; the operator edits it and dispatches it
(``control/add``), where mission control validates it as a mission's own tasks.
"""

from __future__ import annotations

from cams.config.mission import Mission
from cams.config.params import LOCATIONS, params_of, task_points
from cams.config.registry import discover
from cams.config.schema import field_table


def templates(mission: Mission) -> dict[str, str]:
    """Behaviour name -> a ``[[tasks]]`` template, for the behaviours the mission's robots run."""
    known = [xy for t in mission.tasks for _, xy in task_points(t)]  # free, reachable places
    x, y = (known or [mission.robots[0].start])[0][:2]
    middle = f"{x:.1f}, {y:.1f}"
    used = {b for r in mission.robots for b in r.behaviors}
    out = {}
    for b in discover():
        if b.name not in used or b.cls is None:
            continue
        cls = b.cls
        where = set(getattr(cls, "requires", ())) | set(getattr(cls, "accepts", ()))
        lines = ["[[tasks]]", f'id = "{b.name}-1"', f'behavior = "{b.name}"']
        for key in LOCATIONS:
            if key in where:
                point = f"[{middle}, 0.0]" if key == "goal" else f"[{middle}]"
                need = "required" if key in getattr(cls, "requires", ()) else "optional"
                lines.append(f"{key} = {point}  # {need}: x, y{', theta' if key == 'goal' else ''}")
        lines.append("work = 1.0  # how much of it (the behaviour says in what)")
        rows = field_table(params_of(cls))
        if rows:
            lines.append("[tasks.params]")
        for f in rows:
            value = f.default if f.default not in (None, "none") else _blank(f.type)
            said = "required" if f.default is None else f"default {f.default}"
            lines.append(f"{f.key} = {value}  # {f.type}, {said}" + (f": {f.doc}" if f.doc else ""))
        out[b.name] = "\n".join(lines) + "\n"
    return out


def _blank(kind: str) -> str:
    """A value of the type ``cams behaviors`` names, for a parameter to fill in."""
    if "array" in kind:
        return "[]"
    if "number" in kind or "integer" in kind:
        return "0"
    return "false" if "bool" in kind else '""'
