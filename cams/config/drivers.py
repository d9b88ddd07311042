"""A robot's driver in a mission: ``driver = "NAME"`` or ``[robots.driver]`` with its parameters.

``driver = "ros2"`` picks a driver on its defaults; a ``[robots.driver]`` table
names it with ``name`` and gives the driver's own ``Params`` beside it::

    [robots.driver]
    name = "ros2"
    connect = "tcp/10.0.0.7:7447"

Without either, a robot has the simulated body (``sim``). A driver that is not
steppable moves a real body on its own time: it needs ``clock = "wall"`` at
``speed = 1``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from cams.config.params import params_of
from cams.config.schema import Problems, load

DEFAULT = "sim"


@dataclass(frozen=True)
class DriverSpec:
    """A validated driver choice: its name and its typed parameters."""

    name: str = DEFAULT
    params: Any = None


def resolve_driver(
    given: Any, place: str, classes: dict[str, type | str], problems: Problems
) -> DriverSpec | None:
    """The typed driver a robot entry asks for; None (the problem recorded) when invalid."""
    if isinstance(given, DriverSpec):
        return given
    if not isinstance(given, str | dict):
        problems.add(f"{place}.driver", f"expected a driver name or a table, found {given!r}")
        return None
    table = {"name": given} if isinstance(given, str) else dict(given)
    name = table.pop("name", DEFAULT)
    where = f"{place}.driver" + (".name" if not isinstance(given, str) else "")
    if not isinstance(name, str):
        problems.add(where, f"expected a driver name (a string), found {name!r}")
        return None
    cls = classes.get(name)
    if cls is None:
        listing = ", ".join(sorted(classes)) or "none"
        problems.add(where, f"unknown driver {name!r} (installed: {listing})")
        return None
    if isinstance(cls, str):
        problems.add(where, f"driver {name!r} cannot be loaded: {cls}")
        return None
    params = load(params_of(cls), table, f"{place}.driver", problems)
    return None if params is None else DriverSpec(name, params)


def check_clock(
    drivers: list[tuple[str, DriverSpec]],
    classes: dict[str, type | str],
    clock: str,
    speed: float,
    problems: Problems,
) -> None:
    """A real (not steppable) body needs the field clock at speed 1: it keeps its own time."""
    for place, chosen in drivers:
        cls = classes.get(chosen.name)
        if not isinstance(cls, type) or getattr(cls, "steppable", False):
            continue
        if clock != "wall":
            problems.add(
                f"{place}.driver",
                f"driver {chosen.name!r} moves a real body, which mission control's lockstep "
                'cannot step: set [mission] clock = "wall" (the field clock)',
            )
        elif speed != 1.0:
            problems.add(
                f"{place}.driver",
                f"driver {chosen.name!r} moves a real body, which knows no time but the wall's: "
                f"set [mission] speed = 1 (found {speed:g})",
            )
