"""What a plug-in brings of its own configuration: task parameters and robot capabilities.

A behaviour declares both with the typed dataclasses of :mod:`cams.config.schema`
(``spec`` fields: type, default, range, doc):

``Params``
    A frozen dataclass: the parameters of one task of this behaviour. A mission
    gives them in the task's ``params`` table (``[tasks.params]``) and the
    behaviour reads them, typed, as ``task.params``.
``capabilities``
    Capability name → frozen dataclass: what a robot must have to run the
    behaviour. A robot file declares them under ``[capabilities]``
    (``bucket = { capacity = 10 }``, ``drill = {}``); the behaviour reads the
    robot's, typed, with ``Behavior.capability(name)``.

A parameter's ``kind`` says what it means beyond its type, so the rest of CAMS
can check and use it without knowing the plug-in: :data:`POINT` and
:data:`SOURCE`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from cams.config.schema import Problems, load

#: A position in world metres, (x, y) or (x, y, theta), or a list of them: validation
#: checks it lies on the terrain and is reachable; engine-only runs drive through it.
POINT = "point"
#: The id of the mission task whose output this task consumes (the spoil a haul moves):
#: validation checks the task exists; this task's progress never passes that task's.
SOURCE = "source"
KINDS = (POINT, SOURCE)
#: The task keys every task may have; a behaviour's ``requires``/``accepts`` pick from
#: the locations, the rest it declares in its ``Params``.
LOCATIONS = ("site", "goal")


@dataclasses.dataclass(frozen=True)
class NoParams:
    """The parameters of a behaviour that declares none."""


def params_of(cls: type) -> type:
    """The ``Params`` dataclass a behaviour class declares (:class:`NoParams` if none)."""
    params: type = getattr(cls, "Params", NoParams)
    return params


def capabilities_of(cls: type) -> dict[str, type]:
    """Capability name → dataclass, for what a behaviour class needs of its robot."""
    return dict(getattr(cls, "capabilities", {}) or {})


def param_keys(cls: type) -> list[str]:
    """The TOML keys of a behaviour's parameters."""
    return [f.metadata.get("key") or f.name for f in dataclasses.fields(params_of(cls))]


def of_kind(params: Any, kind: str) -> Iterator[tuple[str, Any, dict[str, Any]]]:
    """(key, value, spec metadata) of every given parameter of this kind in a typed ``Params``."""
    if not dataclasses.is_dataclass(params) or isinstance(params, type):
        return
    for f in dataclasses.fields(params):
        value = getattr(params, f.name)
        if f.metadata.get("kind") == kind and value is not None:
            yield f.metadata.get("key") or f.name, value, dict(f.metadata)


def task_points(task: Any) -> Iterator[tuple[str, tuple[float, ...]]]:
    """Every position of a task with its key path in the task: site, goal, params of kind point."""
    for key in LOCATIONS:
        point = getattr(task, key)
        if point is not None:
            yield key, point
    for key, value, _ in of_kind(task.params, POINT):
        if value and isinstance(value[0], (tuple, list)):
            for j, point in enumerate(value):
                yield f"params.{key}[{j}]", tuple(point)
        else:
            yield f"params.{key}", tuple(value)


def task_sources(task: Any) -> list[str]:
    """Ids of the tasks whose output this task consumes (params of kind source)."""
    return [value for _, value, _ in of_kind(task.params, SOURCE)]


def load_capabilities(
    robot_id: str,
    place: str,
    model: Any,
    model_file: Path,
    needs: list[tuple[int, str, dict[str, type]]],
    problems: Problems,
) -> dict[str, Any]:
    """The typed capabilities a robot's behaviours need, from its robot description.

    ``needs`` lists (index in the robot's ``behaviors``, behaviour name, its
    declared capabilities). A capability the
    model lacks is reported at the behaviour in the mission (``place``); a
    capability table of the wrong shape at its key in the robot file.
    """
    have: dict[str, Any] = dict(model.capabilities)
    typed: dict[str, Any] = {}
    in_file = Problems(model_file)
    for j, behavior, wanted in needs:
        for name, schema in wanted.items():
            if name not in have:
                problems.add(
                    f"{place}.behaviors[{j}]",
                    f"robot {robot_id!r} (model {model.name!r}) cannot run behaviour "
                    f"{behavior!r}: it needs capability {name!r}, which {model_file} does not "
                    f"declare (add '{name} = {{ ... }}' under [capabilities])",
                )
            elif name not in typed:
                built = load(schema, have[name], f"capabilities.{name}", in_file)
                if built is not None:
                    typed[name] = built
    problems.lines.extend(line for line in in_file.lines if line not in problems.lines)
    return {**have, **typed}
