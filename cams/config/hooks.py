"""A behaviour's own validation: ``check(task, robots)``, run with the rest of a mission's.

The schema checks each parameter on its own; only the behaviour knows what a
task asks of the robots that could do it (a hole deeper than any drill reaches).
So a behaviour may declare ``check(task, robots) -> problems``: ``task`` typed,
``robots`` every robot that lists the behaviour and has the capabilities it
declares, each with its model and those capabilities typed. Each problem is a
key path inside the task (``params.depth``; ``""`` for the task itself) and a
message, reported as ``tasks[i].params.depth: message`` beside every other
problem of the file, by ``cams validate``, ``cams run`` and every loader alike.
A task it refuses is one no robot could ever start, so refusing it before the
run replaces a mission that would only wait out its time limit.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from cams.config.params import capabilities_of, params_of
from cams.config.schema import Problems

#: One problem a check finds: a key path inside the task and a message.
Problem = tuple[str, str]


@dataclass(frozen=True)
class CapableRobot:
    """A robot that may do a task, as a ``check`` sees it: id, model, typed capabilities."""

    id: str
    model: Any  # a cams.config.robot_model.RobotModel
    capabilities: Mapping[str, Any] = field(default_factory=dict)

    def capability(self, name: str) -> Any:
        """Its capability ``name``, typed by the behaviour's dataclass (KeyError if absent)."""
        return self.capabilities[name]


def capable_robots(
    behavior: str,
    cls: type,
    robots: Sequence[Any],
    models: Mapping[str, Any],
    capabilities: Mapping[str, Mapping[str, Any]],
) -> list[CapableRobot]:
    """The robots that list ``behavior`` and have every capability ``cls`` declares."""
    needs = set(capabilities_of(cls))
    out = []
    for r in robots:
        have = capabilities.get(r.id, {})
        if behavior in r.behaviors and r.model in models and needs <= set(have):
            out.append(CapableRobot(r.id, models[r.model], {k: have[k] for k in needs}))
    return out


def check_hooks(
    tasks: Sequence[Any],
    robots: Sequence[Any],
    models: Mapping[str, Any],
    capabilities: Mapping[str, Mapping[str, Any]],
    classes: Mapping[str, type | str],
    problems: Problems,
) -> None:
    """Run each task's behaviour ``check``; every problem it returns is reported at the task.

    A check that raises, or returns something other than (key path, message)
    pairs, is itself reported at the task's ``behavior``: never a traceback.
    """
    for i, task in enumerate(tasks):
        cls = classes.get(task.behavior)
        if not isinstance(cls, type) or not isinstance(task.params, params_of(cls)):
            continue  # unknown or unloadable behaviour, or bad params: reported already
        check = getattr(cls, "check", None)
        if check is None:
            continue
        place = f"tasks[{i}]"
        capable = capable_robots(task.behavior, cls, robots, models, capabilities)
        try:
            found = list(cls().check(task, capable))
        except Exception as exc:  # a plug-in's bug: said where, not a traceback
            problems.add(
                f"{place}.behavior",
                f"behaviour {task.behavior!r}: its check raised {type(exc).__name__}: {exc}",
            )
            continue
        for item in found:
            if not (isinstance(item, tuple) and len(item) == 2 and isinstance(item[0], str)):
                problems.add(
                    f"{place}.behavior",
                    f"behaviour {task.behavior!r}: its check returned {item!r}, expected "
                    "(key path, message) pairs",
                )
                continue
            path, message = item
            problems.add(f"{place}.{path}" if path else place, str(message))
