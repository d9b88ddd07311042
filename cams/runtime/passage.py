"""One-lane passages: a gap or a corridor too narrow for two robots is taken one way at a time.

Local rules (yield, brake, step aside) untangle two or three robots, but two
groups that meet in a gap only one robot wide jam it: each stops where the
rules tell it, inside, and no one can make way. So before a robot drives into
a one-lane stretch of its reference — where the free width across its way is
less than two robots need to pass (``keep`` and a cell) — it looks for a
teammate coming the other way (:meth:`Passage.against`):

- one **inside** the stretch, moving or not, keeps it: the robot stops short of
  the stretch's mouth (a stop segment, ``traffic_stop`` with ``reason`` =
  ``passage``) and waits until it is out;
- one **about to enter** from the other end (its prediction reaches the
  stretch) keeps it if it is nearer the stretch, first come first served (as
  near, if it has the right of way: listed earlier in the mission).

Teammates going the same way follow each other through. Everything is decided
from the lockstep's team messages, so a seeded mission stays repeatable.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cams.motion.traffic import Mate, nearest
from cams.motion.trajectory import Trajectory
from cams.world.site import SiteMaps

SAMPLE = 0.25  # s between the samples of a reference that are looked at
CAST = 4.0  # m: how far across its way a robot looks for the sides of a passage
TIE = 0.5  # m: two robots this close to even from a passage come to it together


@dataclass(frozen=True)
class Stretch:
    """A one-lane stretch of a reference: when it comes within ``keep`` of it, and its points."""

    t_mouth: float  # the time the reference comes within ``mouth`` of the stretch
    t_out: float  # the time it leaves the stretch
    points: np.ndarray  # (M, 2) centres along it
    heading: np.ndarray  # unit vector from its first point to its last


def widths(site: SiteMaps, points: np.ndarray, headings: np.ndarray) -> np.ndarray:
    """The free width across each point's heading: forbidden space or the map's edge either side."""
    t = site.terrain
    res = t.resolution
    across = np.column_stack([-np.sin(headings), np.cos(headings)])
    steps = np.arange(1, int(CAST / res) + 1) * res
    out = np.zeros(len(points))
    for side in (1.0, -1.0):
        xy = points[:, None, :] + side * across[:, None, :] * steps[None, :, None]
        col = np.rint((xy[..., 0] - t.origin[0]) / res).astype(int)
        row = np.rint((xy[..., 1] - t.origin[1]) / res).astype(int)
        blocked = (row < 0) | (col < 0) | (row >= t.shape[0]) | (col >= t.shape[1])
        on = ~blocked
        blocked[on] = site.forbidden[row[on], col[on]]
        free_steps = np.where(blocked.any(axis=1), blocked.argmax(axis=1), len(steps))
        out += free_steps * res
    return out


def stretches(traj: Trajectory, site: SiteMaps, need: float, mouth: float) -> list[Stretch]:
    """The one-lane stretches of ``traj`` (free width below ``need``), in driving order."""
    times = np.arange(traj.t_start, traj.t_end + SAMPLE, SAMPLE)
    ref = traj.samples(np.minimum(times, traj.t_end))
    xy = ref[:, :2]
    narrow = widths(site, xy, ref[:, 2]) < need
    out: list[Stretch] = []
    i = 0
    while i < len(times):
        if not narrow[i]:
            i += 1
            continue
        j = i
        while j + 1 < len(times) and narrow[j + 1]:
            j += 1
        pts = xy[i : j + 1]
        span = pts[-1] - pts[0]
        length = float(np.hypot(*span))
        if length > 1e-6:
            before = np.flatnonzero(nearest(xy[: i + 1], pts) < mouth)
            mouth = times[before[0]] if len(before) else times[i]
            out.append(Stretch(float(mouth), float(times[j]), pts, span / length))
        i = j + 1
    return out


class Passage:
    """One robot's one-lane stretches ahead, reckoned once per reference."""

    def __init__(self, need: float, keep: float, mouth: float):
        self.need, self.keep, self.mouth = need, keep, mouth
        self._of: Trajectory | None = None
        self._stretches: list[Stretch] = []

    def ahead(self, traj: Trajectory, site: SiteMaps, now: float) -> Stretch | None:
        """The next stretch the robot has not yet entered, if any."""
        if traj is not self._of:
            self._of, self._stretches = traj, stretches(traj, site, self.need, self.mouth)
        return next((s for s in self._stretches if s.t_out > now), None)

    def against(
        self, stretch: Stretch, mates: list[Mate], me: tuple[float, float], rank: int, now: float
    ) -> Mate | None:
        """The teammate that keeps ``stretch`` against this robot, at ``me``, if any.

        Of two coming from either end, the one nearer the stretch goes first
        (within :data:`TIE` metres, the one with the right of way, ``rank``).
        """
        inside_r = 0.5 * self.keep
        for mate in mates:
            if mate.lost:
                continue
            here = float(nearest(np.array([mate.pose]), stretch.points)[0]) < inside_r
            path = np.vstack([mate.pose, mate.ahead]) if len(mate.ahead) else mate.body(now)
            if len(path) < 2 or mate.still(now):
                if here:
                    return mate  # standing in it: no way through until it is out
                continue
            way = path[-1] - path[0]
            if float(np.dot(way, stretch.heading)) >= 0.0:
                continue  # the same way: follow it
            if here:
                return mate
            if not (nearest(path, stretch.points) < inside_r).any():
                continue  # not coming into it
            mine, theirs = nearest(np.array([me, mate.pose]), stretch.points).tolist()
            if theirs < mine - TIE or abs(theirs - mine) <= TIE and mate.rank < rank:
                return mate
        return None
