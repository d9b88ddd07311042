"""Mission tasks (``[[tasks]]``): the core keys every task has, and their validation.

The core table is what every task has: ``id``, ``behavior``, ``work``,
``depends_on``, ``priority``, ``not_before``, and the locations ``site``/``goal``
where its behaviour says so (``requires``/``accepts``). Everything else belongs to
the behaviour: its ``Params`` (:mod:`cams.config.params`), given under the task's
``params`` table and handed to the behaviour typed.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

from cams.config.params import (
    LOCATIONS,
    SOURCE,
    of_kind,
    param_keys,
    params_of,
    task_points,
)
from cams.config.schema import Problems, load, spec

Extent = tuple[float, float, float, float]


@dataclass(frozen=True, kw_only=True)
class TaskSpec:
    """One ``[[tasks]]`` entry; ``params`` is the behaviour's typed ``Params`` once validated."""

    id: str = spec(pattern=r"[A-Za-z0-9_-]+")
    behavior: str = spec()
    site: tuple[float, ...] | None = spec(None, length=2, doc="x, y where the work is")
    goal: tuple[float, ...] | None = spec(None, length=3, doc="x, y, theta to reach")
    work: float = spec(1.0, min=0.0, doc="amount of work, behaviour's units")
    depends_on: list[str] = spec(factory=list)
    priority: int = spec(0, doc="higher first: taken up sooner, and first on the same robot")
    not_before: float = spec(0.0, min=0.0, doc="earliest start, mission seconds")
    params: Any = spec(factory=dict, doc="the behaviour's own parameters ([tasks.params])")


def lift_misplaced_params(tables: Any, classes: dict[str, type | str], problems: Problems) -> Any:
    """Report (and drop) task keys that are parameters of the task's behaviour.

    Before plug-ins owned their parameters, ``points``, ``dump`` and ``source``
    were task keys; such a key now gets an error saying how to write it.
    """
    if not isinstance(tables, list):
        return tables
    core = {f.name for f in dataclasses.fields(TaskSpec)}
    out = []
    for i, table in enumerate(tables):
        cls = classes.get(str(table.get("behavior"))) if isinstance(table, dict) else None
        if not isinstance(cls, type):
            out.append(table)
            continue
        keys = set(param_keys(cls))
        kept = {}
        for key, value in table.items():
            if key not in core and key in keys:
                problems.add(
                    f"tasks[{i}].{key}",
                    f"{key!r} is a parameter of behaviour {table['behavior']!r}: write it in "
                    f"the task's params, as 'params = {{ {key} = ... }}' or under [tasks.params]",
                )
            else:
                kept[key] = value
        out.append(kept)
    return out


def check_unique(ids: list[str], what: str, problems: Problems, places: list[str]) -> None:
    """Report every id used twice, at its second place."""
    seen: dict[str, str] = {}
    for ident, place in zip(ids, places, strict=True):
        if ident in seen:
            problems.add(f"{place}.id", f"duplicate {what} id {ident!r} (first at {seen[ident]})")
        else:
            seen[ident] = place


def check_idle(robots: list[Any], tasks: list[TaskSpec], problems: Problems) -> None:
    """A robot that can do none of the tasks is a problem, unless it is a ``spare``.

    In a mission that ends when its tasks are done such a robot would only stand
    by; a site that keeps idle spares says so with ``spare = true``.
    """
    wanted = sorted({t.behavior for t in tasks})
    for i, robot in enumerate(robots):
        if robot.spare or not robot.behaviors or set(robot.behaviors) & set(wanted):
            continue
        problems.add(
            f"robots[{i}].behaviors",
            f"robot {robot.id!r} can do none of the tasks (its behaviours: "
            f"{', '.join(robot.behaviors)}; the tasks': {', '.join(wanted) or 'none'}): give "
            "it a task it can do, or write 'spare = true' for an idle spare",
        )


def off_terrain(point: tuple[float, ...], extent: Extent | None, what: str) -> str:
    """The problem with a point outside the terrain, or "" when it is on it."""
    if extent is None:
        return ""  # the terrain problem is already reported
    x, y = point[0], point[1]
    if extent[0] <= x <= extent[2] and extent[1] <= y <= extent[3]:
        return ""
    return (
        f"expected a {what} on the terrain (x in [{extent[0]:.10g}, {extent[2]:.10g}], "
        f"y in [{extent[1]:.10g}, {extent[3]:.10g}]), found {list(point)}"
    )


def unknown_behavior(name: str, installed: list[str]) -> str:
    """The message for a behaviour name no installed package registers."""
    return f"unknown behaviour {name!r} (installed: {', '.join(installed) or 'none'})"


def check_tasks(
    tasks: list[TaskSpec],
    offered: set[str] | None,
    classes: dict[str, type | str],
    problems: Problems,
    extent: Extent | None,
) -> list[TaskSpec]:
    """Validate the tasks; return them with their ``params`` typed.

    ``offered`` is the behaviours some robot lists (None when the robots are invalid).
    """
    places = [f"tasks[{i}]" for i in range(len(tasks))]
    check_unique([t.id for t in tasks], "task", problems, places)
    if not tasks:
        problems.add("tasks", "expected at least one task")
    ids = {t.id for t in tasks}
    behavior_of = {t.id: t.behavior for t in tasks}
    typed = []
    for place, task in zip(places, tasks, strict=True):
        cls = classes.get(task.behavior)
        if cls is None:
            problems.add(f"{place}.behavior", unknown_behavior(task.behavior, sorted(classes)))
        elif isinstance(cls, str):
            problems.add(
                f"{place}.behavior", f"behaviour {task.behavior!r} cannot be loaded: {cls}"
            )
        elif offered is not None and task.behavior not in offered:
            problems.add(f"{place}.behavior", f"no robot lists behaviour {task.behavior!r}")
        else:
            _check_locations(task, cls, place, problems)
            params = load(params_of(cls), task.params, f"{place}.params", problems)
            if params is not None:
                task = dataclasses.replace(task, params=params)
        for key, point in task_points(task):
            text = off_terrain(point, extent, "point")
            if text:
                problems.add(f"{place}.{key}", text)
        for j, dep in enumerate(task.depends_on):
            if dep not in ids:
                problems.add(f"{place}.depends_on[{j}]", f"unknown task id {dep!r}")
            elif dep == task.id:
                problems.add(f"{place}.depends_on[{j}]", "a task cannot depend on itself")
        _check_sources(task, place, behavior_of, problems)
        typed.append(task)
    graph = {t.id: [d for d in t.depends_on if d in ids and d != t.id] for t in tasks}
    cycle = find_cycle(graph)
    if cycle:
        first = next(i for i, t in enumerate(tasks) if t.id == cycle[0])
        problems.add(
            f"tasks[{first}].depends_on", f"dependency cycle: {' -> '.join(cycle + [cycle[0]])}"
        )
    return typed


def _check_locations(task: TaskSpec, cls: type, place: str, problems: Problems) -> None:
    """The locations the behaviour ``requires`` are given; no other is (``accepts`` allows)."""
    requires: tuple[str, ...] = tuple(getattr(cls, "requires", ()))
    accepts: tuple[str, ...] = tuple(getattr(cls, "accepts", ()))
    for key in requires:
        if key not in LOCATIONS:
            problems.add(
                f"{place}.behavior",
                f"behaviour {task.behavior!r} requires {key!r}, which is no core task key "
                f"({', '.join(LOCATIONS)}): a plug-in declares its own keys in its Params",
            )
        elif getattr(task, key) is None:
            problems.add(f"{place}.{key}", f"behaviour {task.behavior!r} needs {key!r}")
    for key in LOCATIONS:
        if getattr(task, key) is not None and key not in requires + accepts:
            reads = ", ".join(requires + accepts) or "neither site nor goal"
            problems.add(
                f"{place}.{key}", f"behaviour {task.behavior!r} takes no {key!r} (it reads {reads})"
            )


def _check_sources(
    task: TaskSpec, place: str, behavior_of: dict[str, str], problems: Problems
) -> None:
    for key, value, meta in of_kind(task.params, SOURCE):
        allowed = meta.get("of")
        if value not in behavior_of:
            problems.add(f"{place}.params.{key}", f"unknown task id {value!r}")
        elif value == task.id:
            problems.add(f"{place}.params.{key}", "a task cannot consume its own output")
        elif allowed and behavior_of[value] not in allowed:
            problems.add(
                f"{place}.params.{key}",
                f"expected a task of behaviour {' or '.join(map(repr, allowed))}, "
                f"found {value!r} ({behavior_of[value]})",
            )


def find_cycle(graph: dict[str, list[str]]) -> list[str] | None:
    """One dependency cycle as a list of ids, or None (iterative DFS)."""
    state: dict[str, int] = {}  # 1 = on the stack, 2 = done
    for root in graph:
        if state.get(root):
            continue
        stack: list[tuple[str, int]] = [(root, 0)]
        trail: list[str] = []
        while stack:
            node, i = stack.pop()
            if i == 0:
                state[node] = 1
                trail.append(node)
            children = graph[node]
            if i < len(children):
                stack.append((node, i + 1))
                child = children[i]
                if state.get(child) == 1:
                    return trail[trail.index(child) :]
                if not state.get(child):
                    stack.append((child, 0))
            else:
                state[node] = 2
                trail.pop()
    return None
