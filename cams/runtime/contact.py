"""Contact in the simulated world: bodies are discs, and two that overlap have touched.

Each robot's body is a disc of its model's ``footprint_radius`` centred on its
true pose. Mission control, the one process that sees every robot's true pose,
hands :meth:`Contacts.update` the newest states of the robots in play once a
tick; it computes every pair's surface gap (centre distance minus both radii) in
one vectorised pass, keeps each robot's closest approach to a teammate
(``min_separation``), and returns the pairs that went from apart to overlapping:
the contacts. A pair that stays overlapping is one contact until it separates.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from cams.net.messages import Event, State

COLLISION = "collision"  # the event kind, one for each robot of a contact


@dataclass(frozen=True)
class Contact:
    """Two bodies that came to overlap: ``a`` before ``b`` in the mission's order."""

    a: str
    b: str
    t: float  # simulated s: the newer of the two states
    at: tuple[float, float]  # midpoint of the two centres
    relative_speed: float  # |v_a - v_b|, m/s
    gap: float  # surface gap, m (negative: the overlap)
    tasks: tuple[str | None, str | None] = (None, None)  # the active task of each

    def __str__(self) -> str:
        x, y = self.at
        speed = f"{self.relative_speed:.2f} m/s"
        return f"{self.a} and {self.b} at ({x:.2f}, {y:.2f}), {speed}, gap {self.gap:.3f} m"

    def detail(self, robot: str) -> dict[str, Any]:
        """The ``collision`` event's detail for ``robot`` (one of the two)."""
        return {
            "with": self.b if robot == self.a else self.a,
            "at": [self.at[0], self.at[1]],
            "relative_speed": self.relative_speed,
            "gap": self.gap,
        }

    def events(self) -> list[Event]:
        """The ``collision`` event of each robot, for its own event key."""
        return [
            Event(robot=r, t=self.t, event=COLLISION, task=task, detail=self.detail(r))
            for r, task in zip((self.a, self.b), self.tasks, strict=True)
        ]


#: m: a pair in contact counts as apart again only past this gap (a stopped body's wheel
#: noise moves it by less, and must not make one contact many)
APART = 0.05


class Contacts:
    """Pairwise gaps of one mission's bodies, tick after tick: contacts and closest approaches."""

    def __init__(self, radii: Mapping[str, float]):
        """``radii``: robot id → footprint radius (m), in the mission's order."""
        self.ids = list(radii)
        self.index = {rid: i for i, rid in enumerate(self.ids)}
        self.radius = np.array([float(radii[r]) for r in self.ids])
        n = len(self.ids)
        self.touching = np.zeros((n, n), dtype=bool)  # pairs overlapping at their last look
        self.nearest = np.full(n, math.inf)  # m: each robot's smallest gap to a teammate
        self.hits = np.zeros(n, dtype=np.int64)  # contacts each robot was in
        self.count = 0  # contacts

    def update(self, states: Iterable[State], *, count: bool = True) -> list[Contact]:
        """Take the robots' newest states (the last one of each robot counts); the contacts begun.

        Pairs of which one robot has no state here keep what they were. With
        ``count`` False (a recording replayed) contacts are returned but not counted.
        """
        newest = {s.robot: s for s in states if s.robot in self.index}  # one body each
        present = sorted(newest.values(), key=self._order)
        if len(present) < 2:
            return []
        idx = np.fromiter((self.index[s.robot] for s in present), np.int64, len(present))
        xyv = np.array([(s.pose[0], s.pose[1], s.pose[2], s.v) for s in present])
        x, y = xyv[:, 0], xyv[:, 1]
        r = self.radius[idx]
        gap = np.hypot(x[:, None] - x, y[:, None] - y) - (r[:, None] + r)
        np.fill_diagonal(gap, math.inf)
        self.nearest[idx] = np.minimum(self.nearest[idx], gap.min(axis=1))
        over = gap < 0.0
        pairs = np.ix_(idx, idx)
        began = np.triu(over & ~self.touching[pairs], 1)
        self.touching[pairs] = over | (self.touching[pairs] & (gap < APART))  # apart: for real
        if not began.any():
            return []
        vx, vy = xyv[:, 3] * np.cos(xyv[:, 2]), xyv[:, 3] * np.sin(xyv[:, 2])
        out = []
        for i, j in zip(*np.nonzero(began), strict=True):
            a, b = present[i], present[j]
            out.append(
                Contact(
                    a=a.robot,
                    b=b.robot,
                    t=max(a.t, b.t),
                    at=(float((x[i] + x[j]) / 2), float((y[i] + y[j]) / 2)),
                    relative_speed=float(math.hypot(vx[i] - vx[j], vy[i] - vy[j])),
                    gap=float(gap[i, j]),
                    tasks=(a.task, b.task),
                )
            )
        if count:
            for c in out:
                self.count += 1
                self.hits[[self.index[c.a], self.index[c.b]]] += 1
        return out

    def recorded(self, event: Event) -> None:
        """Count a ``collision`` event of a recording (control resumed): once per contact."""
        other, gap = (event.detail or {}).get("with"), (event.detail or {}).get("gap")
        if event.event != COLLISION or event.robot not in self.index:
            return
        if not isinstance(other, str) or other not in self.index:
            return
        i = self.index[event.robot]
        self.hits[i] += 1
        if isinstance(gap, int | float):
            self.nearest[i] = min(self.nearest[i], gap)
        if self.index[event.robot] < self.index[other]:  # each contact has one such event
            self.count += 1

    def min_separation(self, robot: str) -> float | None:
        """Metres from ``robot``'s surface to the nearest teammate's at its closest (None: none)."""
        m = float(self.nearest[self.index[robot]])
        return m if math.isfinite(m) else None

    def collisions(self, robot: str) -> int:
        """Contacts ``robot`` was in."""
        return int(self.hits[self.index[robot]])

    def _order(self, s: State) -> int:
        return self.index[s.robot]


def contacts_of(events: Iterable[Event]) -> list[Contact]:
    """The contacts a recording's ``collision`` events tell of, once each, in time order.

    Each contact has an event for each of its robots; the pair and the time tell them apart.
    """
    out: dict[tuple[float, frozenset[str]], Contact] = {}
    for e in events:
        d = e.detail or {}
        other, at = d.get("with"), d.get("at")
        if e.event != COLLISION or not isinstance(other, str) or not isinstance(at, list):
            continue
        xy = [float(v) for v in at if isinstance(v, int | float)]
        if len(at) != 2 or len(xy) != 2:
            continue
        speed, gap = d.get("relative_speed"), d.get("gap")
        out.setdefault(
            (round(e.t, 6), frozenset((e.robot, other))),
            Contact(
                a=min(e.robot, other),
                b=max(e.robot, other),
                t=e.t,
                at=(xy[0], xy[1]),
                relative_speed=float(speed) if isinstance(speed, int | float) else math.nan,
                gap=float(gap) if isinstance(gap, int | float) else math.nan,
            ),
        )
    return sorted(out.values(), key=lambda c: (c.t, c.a, c.b))
