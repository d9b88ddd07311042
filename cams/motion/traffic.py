"""Teammates as moving discs: their predicted motion, space-time conflicts, standoffs, refuges.

A robot knows each teammate from its ALLIANCE activity: its pose at the
activity's instant and ``ahead``, the points its reference passes every
``ahead_dt`` seconds after it (empty: it stays where it is). Between the points
a teammate is predicted by straight lines; past the last it rests there. A
teammate heard from longer ago than its prediction covers, or lost, may have
stopped anywhere on what it said it would drive, so it is that whole stretch
(:meth:`Mate.body`).

Bodies are discs of ``footprint_radius``; two robots keep ``separation`` metres
between their surfaces (the robot file's ``[safety] separation``, the larger of
the two robots').
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from cams.motion.trajectory import Trajectory
from cams.world.terrain import Terrain

AHEAD_POINTS = 8  # points of a robot's reference broadcast with its activity
AHEAD_MIN = 4.0  # s: the shortest stretch they cover
STILL = 0.01  # m: a prediction that moves less than this over its stretch is a robot at rest
MARGIN = 0.25  # m kept beyond footprints and separation: what predictions and tracking miss


@dataclass
class Mate:
    """One teammate as this robot last heard of it."""

    id: str
    radius: float
    separation: float
    rank: int  # the mission file's order: the lower, the stronger its right of way
    t: float = 0.0
    pose: tuple[float, float] = (0.0, 0.0)
    ahead: np.ndarray = field(default_factory=lambda: np.empty((0, 2)))
    ahead_dt: float = 0.0
    waiting_for: str | None = None
    route: np.ndarray = field(default_factory=lambda: np.empty((0, 2)))
    lost: bool = False
    immobile: bool = False  # it says it cannot move: no use waiting for it to make way

    def hear(
        self,
        t: float,
        pose: tuple[float, float],
        ahead: list[list[float]],
        ahead_dt: float,
        waiting_for: str | None,
        route: list[list[float]],
        immobile: bool = False,
    ) -> None:
        """Take a newer activity (an older one changes nothing)."""
        if t < self.t:
            return
        self.t, self.pose, self.lost = t, pose, False
        self.ahead = np.asarray(ahead, dtype=float).reshape(-1, 2)
        self.ahead_dt, self.waiting_for = ahead_dt, waiting_for
        self.route = np.asarray(route, dtype=float).reshape(-1, 2)
        self.immobile = immobile

    @property
    def horizon(self) -> float:
        """The time its prediction ends."""
        return self.t + len(self.ahead) * self.ahead_dt

    def at(self, times: np.ndarray) -> np.ndarray:
        """Predicted centres at ``times``, an (M, 2) array."""
        if not len(self.ahead) or self.ahead_dt <= 0.0:
            return np.tile(self.pose, (len(times), 1))
        knots = self.t + self.ahead_dt * np.arange(len(self.ahead) + 1)
        xy = np.vstack([self.pose, self.ahead])
        return np.column_stack(
            [np.interp(times, knots, xy[:, 0]), np.interp(times, knots, xy[:, 1])]
        )

    def still(self, now: float) -> bool:
        """Whether it stays put from ``now`` on: at rest, lost, or not heard for its prediction."""
        if self.lost or not len(self.ahead) or now >= self.horizon:
            return True
        rest = self.at(np.array([now, self.horizon]))
        return float(np.hypot(*(rest[1] - rest[0]))) < STILL

    def body(self, now: float) -> np.ndarray:
        """Centres that together cover where it is: one point if it is known, else a stretch.

        A teammate lost or not heard for longer than its prediction covers may
        have stopped anywhere along it, so every point from its pose to where
        the prediction ends is taken (a capsule of discs).
        """
        if not self.lost and now < self.horizon or not len(self.ahead):
            return self.at(np.array([now]))
        return np.vstack([self.pose, self.ahead])


def ahead_of(traj: Trajectory | None, t: float, period: float) -> tuple[list, float]:
    """The ``ahead`` points and their spacing to broadcast for a reference at time t.

    They cover :data:`AHEAD_MIN` seconds past the next broadcast (``period``
    seconds away), so a teammate's prediction never runs out while the robot
    lives. Empty when the reference rests over the whole stretch.
    """
    if traj is None or t >= traj.t_end:
        return [], 0.0
    dt = (AHEAD_MIN + period) / AHEAD_POINTS
    xy = traj.samples(t + dt * np.arange(1, AHEAD_POINTS + 1))[:, :2]
    return xy.tolist(), dt


def coasting(
    pose: tuple[float, float, float], v: float, omega: float, period: float
) -> tuple[list, float]:
    """``ahead`` for a body driven without a reference: on at its speed and turn rate."""
    dt = (AHEAD_MIN + period) / AHEAD_POINTS
    t = dt * np.arange(1, AHEAD_POINTS + 1)
    th = pose[2] + omega * t
    if abs(omega) < 1e-9:
        x, y = pose[0] + v * t * math.cos(pose[2]), pose[1] + v * t * math.sin(pose[2])
    else:
        x = pose[0] + v / omega * (np.sin(th) - math.sin(pose[2]))
        y = pose[1] - v / omega * (np.cos(th) - math.cos(pose[2]))
    return np.column_stack([x, y]).tolist(), dt


def nearest(points: np.ndarray, centres: np.ndarray) -> np.ndarray:
    """Each point's distance to the nearest of ``centres`` (inf if there are none)."""
    if not len(centres):
        return np.full(len(points), np.inf)
    d = np.hypot(points[:, None, 0] - centres[None, :, 0], points[:, None, 1] - centres[None, :, 1])
    return d.min(axis=1)


def discs(grid: Terrain, centres: np.ndarray, radius: float) -> np.ndarray:
    """Cells of ``grid`` whose sample lies within ``radius`` of any of ``centres``."""
    shape, resolution, (x0, y0) = grid.shape, grid.resolution, grid.origin
    mask = np.zeros(shape, dtype=bool)
    reach = int(math.ceil(radius / resolution)) + 1
    for x, y in np.asarray(centres, dtype=float).reshape(-1, 2):
        c0, r0 = round((x - x0) / resolution), round((y - y0) / resolution)
        rows = np.arange(max(0, r0 - reach), min(shape[0], r0 + reach + 1))
        cols = np.arange(max(0, c0 - reach), min(shape[1], c0 + reach + 1))
        if not len(rows) or not len(cols):
            continue
        ys = y0 + rows[:, None] * resolution
        xs = x0 + cols[None, :] * resolution
        inside = np.hypot(xs - x, ys - y) <= radius
        mask[rows[0] : rows[-1] + 1, cols[0] : cols[-1] + 1] |= inside
    return mask


def band(grid: Terrain, route: np.ndarray, radius: float) -> np.ndarray:
    """Cells of ``grid`` within ``radius`` of a polyline."""
    return discs(grid, densify(route, 0.25 * grid.resolution), radius)


def densify(route: np.ndarray, step: float) -> np.ndarray:
    """A polyline's points with more between them, so that none is ``step`` from the next."""
    route = np.asarray(route, dtype=float).reshape(-1, 2)
    if len(route) < 2:
        return route
    pieces = [route[:1]]
    for a, b in zip(route[:-1], route[1:], strict=True):
        n = max(1, int(math.ceil(math.dist(a, b) / step)))
        pieces.append(a + (b - a) * (np.arange(1, n + 1) / n)[:, None])
    return np.vstack(pieces)


def refuge(
    passable: np.ndarray, free: np.ndarray, start: tuple[int, int]
) -> tuple[int, int] | None:
    """The ``free`` cell nearest ``start`` by 8-connected steps through ``passable`` cells.

    None if no free cell can be reached. ``start`` itself counts as passable
    (the robot stands there, perhaps in a margin).
    """
    if free[start]:
        return start
    rows, cols = free.shape
    seen = np.zeros_like(free)
    seen[start] = True
    frontier = [start]
    while frontier:
        nxt = []
        for r, c in frontier:
            for dr in (-1, 0, 1):
                for dc in (-1, 0, 1):
                    q = (r + dr, c + dc)
                    if not (0 <= q[0] < rows and 0 <= q[1] < cols) or seen[q] or not passable[q]:
                        continue
                    if free[q]:
                        return q
                    seen[q] = True
                    nxt.append(q)
        frontier = nxt
    return None


def ring_points(centre: tuple[float, float], radius: float, n: int = 24) -> np.ndarray:
    """``n`` points evenly on a circle: the candidate standoffs around a work point."""
    a = 2.0 * math.pi * np.arange(n) / n
    return np.column_stack([centre[0] + radius * np.cos(a), centre[1] + radius * np.sin(a)])
