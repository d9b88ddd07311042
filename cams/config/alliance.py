"""The ``[alliance]`` table: ALLIANCE parameters per behaviour set, and their resolution.

Mission defaults are overlaid with each robot's ``[robots.alliance.<set>]``
overrides. ``adaptive`` (L-ALLIANCE, the default) lets the engine raise ``phi``
and ``lambda`` from estimated and learned task times; ``adaptive = false`` is
Parker's ALLIANCE with the constants as written.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

from cams.config.schema import NON_NEGATIVE, POSITIVE, Problems, load, spec


@dataclass(frozen=True, kw_only=True)
class AllianceParams:
    """ALLIANCE parameters of one behaviour set (Parker 1998); times in seconds."""

    theta: float = spec(10.0, **POSITIVE, doc="activation threshold")
    delta_slow: float = spec(0.1, **NON_NEGATIVE, doc="impatience rate while a teammate works")
    delta_fast: float = spec(2.0, **POSITIVE, doc="impatience rate otherwise")
    phi: float = spec(60.0, **POSITIVE, doc="time a teammate is allowed on the task")
    psi: float = spec(30.0, **POSITIVE, doc="active time before yielding to a teammate")
    lambda_: float = spec(300.0, **POSITIVE, key="lambda", doc="active time before giving up")
    rho: float = spec(2.0, **POSITIVE, doc="activity broadcast rate, Hz")
    tau: float = spec(3.0, **POSITIVE, doc="silence after which a teammate counts as failed")
    adaptive: bool = spec(True, doc="L-ALLIANCE: phi and lambda from estimated task times")
    tolerance: float = spec(1.5, min=1.0, doc="phi, lambda >= tolerance x estimated time")
    stall_time: float | None = spec(
        None,
        **POSITIVE,
        doc="s without progress before a claim loses phi (default tolerance x estimate)",
    )


def resolve_alliance(
    robots: list[Any], defaults_: AllianceParams, problems: Problems
) -> dict[str, dict[str, AllianceParams]]:
    """Per robot, per behaviour set: mission defaults overlaid with the robot's overrides.

    ``robots`` are the mission's ``RobotSpec`` entries (not imported: mission imports this).
    """
    defaults = {
        (f.metadata.get("key") or f.name): getattr(defaults_, f.name)
        for f in dataclasses.fields(AllianceParams)
        if getattr(defaults_, f.name) is not None  # an unset optional stays unset
    }
    resolved: dict[str, dict[str, AllianceParams]] = {}
    for i, robot in enumerate(robots):
        per_set: dict[str, AllianceParams] = {}
        for name, override in robot.alliance.items():
            where = f"robots[{i}].alliance.{name}"
            if name not in robot.behaviors:
                problems.add(
                    where,
                    f"overrides a behaviour set the robot does not list "
                    f"(its sets: {', '.join(robot.behaviors)})",
                )
                continue
            if not isinstance(override, dict):
                problems.add(where, "expected a table of ALLIANCE parameters")
                continue
            params = load(AllianceParams, {**defaults, **override}, where, problems)
            if params is not None:
                per_set[name] = params
        resolved[robot.id] = {b: per_set.get(b, defaults_) for b in robot.behaviors}
    return resolved
