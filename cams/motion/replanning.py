"""Replanning in the loop (paper §IV, DESIGN §4): on the move, or stop and start up again.

When the map changes and the trajectory still to be driven crosses newly
forbidden space, PP has two ways on (:meth:`Navigator.update_map
<cams.motion.navigation.Navigator.update_map>`):

* **on the move** — the new trajectory keeps the reference up to a lead and goes
  on from there (:func:`leads_at`, nearest first). At speed, the lead ends in a
  straight chord along the reference's heading (the stopping distance at its speed
  plus a cell), which must stay clear and end :data:`JOIN_MARGIN` before the first
  newly forbidden point; D* Lite replans from the chord's end cell and the speed
  is carried on (``join = "speed"``). The lead leaves the reference at this
  instant if it can; if not (the reference is turning in place, the chord meets
  forbidden space along a field's edge, the new path cannot take the speed), it
  follows the reference, still clear, to the end of a later row where it runs
  straight (a chord on from there) or comes to rest anyway, as at the end of a
  turn in place: the new path then starts from that rest with a turn in place
  (``join = "rest"``). Position, heading and speed stay continuous, and no stop
  is inserted;
* **stop and startup** (the paper's path) — no lead works: the obstacle is within
  reach, every chord is blocked, no path leaves a lead, or none can take the speed
  (it would brake harder than a_max): a stop segment ramps down at a_max, D* Lite
  replans from the rest cell and a startup leads onto the new path (or the robot
  stays stopped and says why). The reason given is why the reference could not
  be left at the change's instant.

The :class:`ReplanResult` says which happened, and its events report it.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from cams.config.robot_model import RobotModel
from cams.motion.geometry import grid_lookup
from cams.motion.segments import Segment, piece_of
from cams.motion.trajectory import Trajectory
from cams.world.site import SiteMaps

JOIN_MARGIN = 1.0  # m beyond the lead that a replan on the move keeps from new obstacles
HEADROOM = 0.8  # trajectory_from_path's default: the reference brakes at this share of a_max

# why a stop segment was inserted (the stop_inserted event's "reason")
WITHIN_REACH = "obstacle within the stopping distance plus margin"
NOT_MOVING = "reference turning in place or at rest"
NO_JOIN = "the new path cannot take the current speed in time"
BLOCKED_LEAD = "the lead chord along the heading is blocked"
NO_WAY = "no path from the lead chord"

ChordTest = Callable[[tuple[float, float], tuple[float, float]], bool]


MAX_LEADS = 4  # places along the reference a replan on the move tries, nearest first
STRAIGHT = 1e-12  # rad/s: a row ending with |ω| below this ends on a straight or at rest


@dataclass(frozen=True)
class Lead:
    """Where a replan on the move leaves the current reference, and how it goes on.

    ``rows`` are the reference up to that point: cut at the change's time t, or
    followed further to the end of a row where it runs straight or rests. At
    speed the new path goes on along a chord on the heading (``end``); from a rest
    of the reference (a turn in place ending, a rest it reaches anyway) it starts
    from rest there, turning in place onto the new path (``end`` is None).
    """

    rows: list[Segment]  # the reference up to where the new trajectory leaves it
    end: tuple[float, float] | None  # the chord's end; None: from the rest at rows[-1]

    @property
    def join(self) -> str:
        """``speed`` (along the chord at the reference's speed) or ``rest`` (from its rest)."""
        return "rest" if self.end is None else "speed"

    @property
    def start(self) -> tuple[float, float]:
        """The point whose cell D* Lite replans from."""
        last = self.rows[-1]
        return self.end if self.end is not None else (last.x, last.y)


def _lead(
    rows: list[Segment], model: RobotModel, room: float, resolution: float, blocked: ChordTest
) -> Lead | str:
    """The lead leaving the reference at rows[-1], with ``room`` metres to the obstacle."""
    last = rows[-1]
    if last.v <= 0.0:
        return NOT_MOVING if abs(last.omega) > STRAIGHT else Lead(rows, None)
    length = last.v**2 / (2.0 * HEADROOM * model.limits.a_max) + resolution
    if room <= length + JOIN_MARGIN:
        return WITHIN_REACH
    end = (last.x + length * math.cos(last.theta), last.y + length * math.sin(last.theta))
    return BLOCKED_LEAD if blocked((last.x, last.y), end) else Lead(rows, end)


def leads_at(
    traj: Trajectory,
    t: float,
    model: RobotModel,
    hit: float,
    resolution: float,
    blocked: ChordTest,
) -> tuple[list[Lead], str | None]:
    """Leads for a replan on the move at time t, nearest first, and why none leaves at t.

    The first leaves the reference at t. When that cannot be (the reference is
    turning in place, its chord meets forbidden space, ...), or the new path
    cannot take its speed, the later ones follow the reference, which is still
    clear, to the end of a row where it runs straight (a chord on from there) or
    comes to rest (the end of a turn in place), up to :data:`JOIN_MARGIN` before
    ``hit``, the distance along the reference to the first newly forbidden point.
    ``blocked(a, b)`` says whether the chord a→b meets forbidden space.
    """
    cut = [r for r in traj.insert_stop(t, model).table if r.t <= t + 1e-9]  # t itself: its row
    first = _lead(cut, model, hit, resolution, blocked)
    out = [first] if isinstance(first, Lead) else []
    driven = sum(piece_of(r).length for r in cut[1:])
    s = 0.0
    for j, row in enumerate(traj.table[1:], start=1):
        s += piece_of(row).length
        if row.t <= t or abs(row.omega) > STRAIGHT:
            continue
        if s - driven >= hit - JOIN_MARGIN or len(out) >= MAX_LEADS:
            break
        lead = _lead(list(traj.table[: j + 1]), model, hit - (s - driven), resolution, blocked)
        if isinstance(lead, Lead):
            out.append(lead)
    return out, None if isinstance(first, Lead) else first


@dataclass(frozen=True)
class ReplanResult:
    """What one map change did to PP (see :meth:`Navigator.update_map`).

    Attributes:
        cells: how many cells became forbidden.
        stopped: the trajectory still to be driven crossed them, so a stop was inserted.
        stopped_short: the obstacle lies within the stopping distance: the stop
            ramp (at a_max, as fast as allowed) itself meets the new forbidden space.
        stop_t, stop_xy: where the stop segment begins (the reference at the change).
        rest_t, rest_xy: where the robot comes to rest; the startup begins there.
        start_cell: the cell the replan started from (the rest cell, or the nearest
            free cell when the robot comes to rest inside forbidden space; on the
            move, the cell at the end of the lead).
        goal_cell: the goal's cell.
        cost_before: optimal cost from ``start_cell`` to the goal on the old map.
        cost_after: the same on the updated map (equal to a fresh A*); None if unreachable.
        seconds: wall time of the D* Lite update and replan.
        expanded: cells the replan expanded.
        unreachable: why the goal cannot be reached any more (the robot then stays
            stopped), else None.
        on_the_move: replanned without a stop segment: the new trajectory is the
            reference up to ``t_lead``, then the new path (then ``rest_*`` are None);
            ``stop_t``, ``stop_xy`` are the reference at the change.
        join: how it went on (:attr:`Lead.join`): ``speed``, along a chord at the
            reference's speed, or ``rest``, from a rest the reference reached anyway
            (the end of a turn in place), turning in place onto the new path.
        t_lead: when the new trajectory leaves the old reference (>= ``stop_t``).
        reason: why a stop was inserted (:data:`WITHIN_REACH`, :data:`NOT_MOVING`,
            :data:`BLOCKED_LEAD`, :data:`NO_JOIN`, :data:`NO_WAY`), else None.
    """

    cells: int
    stopped: bool = False
    stopped_short: bool = False
    stop_t: float | None = None
    stop_xy: tuple[float, float] | None = None
    rest_t: float | None = None
    rest_xy: tuple[float, float] | None = None
    start_cell: tuple[int, int] | None = None
    goal_cell: tuple[int, int] | None = None
    cost_before: float | None = None
    cost_after: float | None = None
    seconds: float = 0.0
    expanded: int = 0
    unreachable: str | None = None
    on_the_move: bool = False
    join: str | None = None
    t_lead: float | None = None
    reason: str | None = None

    def _replanned(self) -> tuple[str, dict]:
        return (
            "replanned",
            {
                "cost_before": self.cost_before,
                "cost_after": self.cost_after,
                "seconds": self.seconds,
                "expanded": self.expanded,
                "from_cell": list(self.start_cell),
                "to_cell": list(self.goal_cell),
                "on_the_move": self.on_the_move,
            },
        )

    def events(self) -> list[tuple[str, dict]]:
        """The events this change calls for, (kind, fields), in the order they happen."""
        if self.on_the_move:
            kind, fields = self._replanned()
            at = {"t_join": self.stop_t, "at": list(self.stop_xy), "t_lead": self.t_lead}
            return [(kind, {**fields, **at, "join": self.join})]
        if not self.stopped:
            return []
        out = [
            (
                "stop_inserted",
                {
                    "t_stop": self.stop_t,
                    "at": list(self.stop_xy),
                    "t_rest": self.rest_t,
                    "rest": list(self.rest_xy),
                    "stopped_short": self.stopped_short,
                    "reason": self.reason,
                },
            )
        ]
        if self.unreachable is not None:
            return [*out, ("unreachable", {"reason": self.unreachable})]
        return [
            *out,
            self._replanned(),
            ("startup", {"t_start": self.rest_t, "at": list(self.rest_xy)}),
        ]


def free_cell(forbidden: np.ndarray, cell: tuple[int, int]) -> tuple[int, int]:
    """``cell`` if it is free, else the nearest free cell (to back out of a margin)."""
    if not forbidden[cell] or forbidden.all():
        return cell
    _, (rows, cols) = ndimage.distance_transform_edt(forbidden, return_indices=True)
    return int(rows[cell]), int(cols[cell])


def first_hit(
    traj: Trajectory, t0: float, t1: float, mask: np.ndarray, site: SiteMaps
) -> float | None:
    """Distance along the reference from t0 to where it first enters a cell of ``mask``.

    Sampled every quarter cell at the robot's top speed, so no cell is skipped;
    None if it does not enter one before t1.
    """
    if not mask.any() or t1 <= t0:
        return None
    v = max(abs(r.v) for r in traj.table) or 1.0
    step = 0.25 * site.terrain.resolution / v
    times = np.append(np.arange(t0, t1, step), t1)
    xy = traj.samples(times)[:, :2]
    hit = np.flatnonzero(grid_lookup(mask, site.terrain.resolution, site.terrain.origin)(xy))
    if not len(hit):
        return None
    return float(np.hypot(*np.diff(xy[: hit[0] + 1], axis=0).T).sum())
