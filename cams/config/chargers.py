"""Chargers (``[[chargers]]``) and the battery keys of a mission's robots, checked together.

A charger stands at ``at`` and serves ``slots`` robots at once, each at its own
slot point: one slot is the charger's point itself; several lie evenly on a
circle round it, far enough apart for the largest robot with a battery
(:func:`slot_points`). Only robots whose model has a ``[battery]`` use
chargers; ``[[robots]] charge`` (the state of charge at the start) is theirs
alone. Whether each charger can be reached, and each robot reach one, is a
question of the terrain (:mod:`cams.world.feasibility`); whether a task can be
done and a charger reached again on a full battery one of energy
(:mod:`cams.team.reach`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from cams.config.schema import Problems, spec

NAME = r"[A-Za-z0-9_-]+"
SLOT_GAP = 0.5  # m between the bodies of two robots charging side by side
MAX_SLOTS = 64
RECHARGE = "recharge"  # the behaviour every robot with a battery runs, never a task's


@dataclass(frozen=True, kw_only=True)
class Charger:
    """One ``[[chargers]]`` entry."""

    id: str = spec(pattern=NAME)
    at: tuple[float, ...] = spec(length=2, doc="x, y (m)")
    slots: int = spec(1, min=1, max=MAX_SLOTS, doc="robots it charges at once")


def slot_spacing(radii: Sequence[float], separations: Sequence[float]) -> float:
    """Metres between neighbouring slot points: two of the largest bodies and a gap."""
    return 2.0 * max(radii, default=0.0) + max(separations, default=0.0) + SLOT_GAP


def slot_points(charger: Charger, spacing: float) -> list[tuple[float, float]]:
    """Where each slot's robot stands: the charger's point, or a ring of ``slots`` round it.

    The ring's radius puts neighbouring points ``spacing`` apart; slot 0 lies east.
    """
    x, y = charger.at
    n = charger.slots
    if n == 1:
        return [(float(x), float(y))]
    radius = spacing / (2.0 * math.sin(math.pi / n))
    return [
        (x + radius * math.cos(2.0 * math.pi * i / n), y + radius * math.sin(2.0 * math.pi * i / n))
        for i in range(n)
    ]


def check_chargers(
    chargers: Sequence[Charger],
    robots: Sequence[Any],
    models: dict[str, Any],
    extent: tuple[float, float, float, float] | None,
    problems: Problems,
) -> None:
    """Unique ids, points on the terrain, and battery keys only where there is a battery.

    A robot's ``charge`` needs a model with a ``[battery]``; chargers need a robot
    with one, and a robot with one needs a charger.
    """
    seen: set[str] = set()
    for i, c in enumerate(chargers):
        if c.id in seen:
            problems.add(f"chargers[{i}].id", f"duplicate charger id {c.id!r}")
        seen.add(c.id)
        if extent is not None and not (
            extent[0] <= c.at[0] <= extent[2] and extent[1] <= c.at[1] <= extent[3]
        ):
            problems.add(
                f"chargers[{i}].at",
                f"expected a point on the terrain [{extent[0]:g}, {extent[2]:g}] x "
                f"[{extent[1]:g}, {extent[3]:g}], found [{c.at[0]:g}, {c.at[1]:g}]",
            )
    battery = []
    for i, r in enumerate(robots):
        for j, name in enumerate(r.behaviors):
            if name == RECHARGE:
                problems.add(
                    f"robots[{i}].behaviors[{j}]",
                    f"expected no {RECHARGE!r}: every robot with a [battery] has it implicitly",
                )
        model = models.get(r.model)
        if model is None:
            continue
        if model.battery is not None:
            battery.append(r.id)
        elif r.charge is not None:
            problems.add(
                f"robots[{i}].charge",
                f"robot {r.id!r} (model {r.model!r}) has no [battery] in its description: "
                "expected no charge",
            )
    if chargers and not battery and models:
        problems.add(
            "chargers",
            "expected a robot with a [battery] to use them, found none (a model's [battery] "
            "table gives one)",
        )
    if battery and not chargers:
        problems.add(
            "chargers",
            f"missing required key: robot(s) {', '.join(battery)} run on a battery, "
            "so the mission needs [[chargers]] entries",
        )
