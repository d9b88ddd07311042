"""Trajectory generation (DESIGN §4, paper §III-B): path → smooth segments → time-optimal profile.

A planner path (grid points in world metres) becomes a :class:`Trajectory`:

1. **Waypoints.** Ramer–Douglas–Peucker drops points that are collinear or nearly
   so; a shortcut is accepted only if the straight line between its ends stays
   out of the forbidden mask, so the polyline never enters a cell the path avoided.
2. **Segments.** Each corner of the polyline is replaced by a symmetric fillet
   clothoid (type 2) → arc (type 1) → clothoid (type 2), joined by lines (type 0).
   Curvature goes to zero at every junction, so heading *and* ω = v κ are
   continuous. The fillet is shrunk (a similarity transform, which scales its
   set-back exactly) to fit between neighbours and again if its sampled curve
   touches a forbidden cell; a corner that cannot be filleted safely becomes a
   point turn (an arc of radius 0) at rest, on the verified polyline.
3. **Velocity profile.** Along arc length the speed cap is piecewise constant:
   v_max, v_I inside the slow zone, ω_max/|κ|, ω_I/|κ| on rough patches, and on
   clothoids √(γ_max / 2|σ|); acceleration is a_max, lowered on curves so that
   |ω̇| = |a κ + v² σ| ≤ γ_max. A forward and a backward pass give the
   time-optimal (trapezoidal, |a| = a_max or 0) profile from rest to rest.
   Point turns get their own trapezoid in ω under ω_max (ω_I on rough ground)
   and γ_max.
4. **The table.** One :class:`Segment` row per piece of constant acceleration
   (so a straight run is three rows: ramp up, cruise, ramp down). A row holds
   the segment number, type, parameters, ending waypoint (x, y, θ), velocity
   (v, ω) at its end and its end time. Row 0 (kind ``start``) is the initial
   pose at rest. The rows alone define the trajectory, so CSV and JSON round
   trips are lossless.

Stops and startups (replanning, DESIGN §4): :meth:`Trajectory.insert_stop` ramps
down at a_max along the current geometry; :meth:`Trajectory.startup` leads from
the stopped pose onto a new path. Both keep position, heading and speed continuous.

Region tests (``slow_zone_fn``, ``rough_fn``, ``forbidden_fn``) are callables that
take an (M, 2) array of world points and return an (M,) bool array;
:func:`grid_lookup` makes one from a boolean grid mask (nearest sample, as in the
foundation's grid convention).
"""

from __future__ import annotations

import csv
import io
import json
import math
from bisect import bisect_right
from collections.abc import Sequence

import numpy as np

from cams.config.robot_model import RobotModel
from cams.motion.geometry import grid_lookup, pieces_along, waypoints
from cams.motion.profile import timed_rows, with_headroom
from cams.motion.segments import (
    ARC,
    CLOTHOID,
    COLUMNS,
    EPS,
    FORMAT_VERSION,
    KINDS,
    LINE,
    Piece,
    PointTest,
    Segment,
    advance,
    advance_many,
    make_row,
    piece_of,
    same_point,
    wrap_angle,
)

__all__ = [
    "COLUMNS",
    "Segment",
    "Trajectory",
    "TrajectoryError",
    "grid_lookup",
    "trajectory_from_path",
    "waypoints",
]


class TrajectoryError(ValueError):
    """A table that does not describe a trajectory; the message names the row."""


class Trajectory:
    """A timed reference q_r(t) = (x_r, y_r, θ_r) with (v_r, ω_r), built from table rows.

    Before the first row's time the reference rests at the start pose; after the
    last it rests at the end pose. Heading is not wrapped, so it is continuous.
    """

    def __init__(self, rows: Sequence[Segment]):
        """Check the rows and precompute what :meth:`sample` needs."""
        rows = tuple(rows)
        if not rows or rows[0].kind != "start":
            raise TrajectoryError("row 0 must be the 'start' row (the initial pose at rest)")
        n = len(rows) - 1
        self._rows = rows
        self._t1 = [r.t for r in rows[1:]]
        self._pieces = []
        self._acc = []
        for i, (prev, row) in enumerate(zip(rows, rows[1:], strict=False), start=1):
            self._check_row(i, prev, row)
            piece = piece_of(row)
            dt = row.t - prev.t
            rate0, rate1 = (prev.omega, row.omega) if piece.spin is not None else (prev.v, row.v)
            self._pieces.append(piece)
            self._acc.append((rate1 - rate0) / dt if dt > 0.0 else 0.0)
        self._n = n
        self.length = float(sum(p.length for p in self._pieces))

    @staticmethod
    def _check_row(i: int, prev: Segment, row: Segment) -> None:
        """Raise TrajectoryError if row i cannot follow ``prev``."""
        values = (*row.params, row.x, row.y, row.theta, row.v, row.omega, row.t)
        if not all(math.isfinite(v) for v in values):
            raise TrajectoryError(f"row {i}: every number must be finite")
        if row.type not in (LINE, ARC, CLOTHOID) or row.kind not in KINDS[1:]:
            raise TrajectoryError(
                f"row {i}: type must be 0, 1 or 2 and kind one of "
                f"{', '.join(KINDS[1:])}; found {row.type!r}, {row.kind!r}"
            )
        if row.seg != i:
            raise TrajectoryError(f"row {i}: segment number is {row.seg}, expected {i}")
        dt = row.t - prev.t
        piece = piece_of(row)
        if dt < 0.0 or piece.length < 0.0 or row.v < 0.0 or (row.type == ARC and row.params[2] < 0):
            raise TrajectoryError(
                f"row {i}: time, length, radius and speed must not decrease below zero"
            )
        if piece.spin is None:
            travelled = 0.5 * (prev.v + row.v) * dt
        else:
            travelled = 0.5 * (prev.omega + row.omega) * dt
            if row.v != 0.0 or prev.v != 0.0:
                raise TrajectoryError(f"row {i}: a point turn must start and end with v = 0")
        expected = piece.length if piece.spin is None else piece.spin
        if abs(travelled - expected) > 1e-6 * max(1.0, abs(expected)):
            raise TrajectoryError(
                f"row {i}: speeds and time cover {travelled:.9g}, but the "
                f"segment is {expected:.9g} long"
            )

    # -- the reference ----------------------------------------------------------------------

    @property
    def table(self) -> tuple[Segment, ...]:
        """The rows, row 0 being the start."""
        return self._rows

    @property
    def t_start(self) -> float:
        """Time of the start row."""
        return self._rows[0].t

    @property
    def t_end(self) -> float:
        """Time the reference comes to its final rest."""
        return self._rows[-1].t

    @property
    def duration(self) -> float:
        """Seconds from start to final rest."""
        return self.t_end - self.t_start

    @property
    def end_pose(self) -> tuple[float, float, float]:
        """Final (x, y, θ)."""
        r = self._rows[-1]
        return r.x, r.y, r.theta

    def sample(self, t: float) -> tuple[float, float, float, float, float]:
        """Reference (x_r, y_r, θ_r, v_r, ω_r) at time t."""
        i = bisect_right(self._t1, t)
        if i >= self._n:
            r = self._rows[-1]
            return r.x, r.y, r.theta, r.v, r.omega
        prev = self._rows[i]
        tau = max(0.0, t - prev.t)
        piece, acc = self._pieces[i], self._acc[i]
        if piece.spin is not None:
            omega = prev.omega + acc * tau
            return prev.x, prev.y, prev.theta + tau * (prev.omega + 0.5 * acc * tau), 0.0, omega
        v = prev.v + acc * tau
        s = min(piece.length, tau * (prev.v + 0.5 * acc * tau))
        x, y, th = advance(prev.x, prev.y, prev.theta, piece.k0, piece.sg, s)
        return x, y, th, v, v * (piece.k0 + piece.sg * s)

    def samples(self, times: np.ndarray) -> np.ndarray:
        """:meth:`sample` over an array of times: an (M, 5) array of x, y, θ, v, ω."""
        times = np.asarray(times, dtype=float)
        out = np.empty((times.size, 5))
        last = self._rows[-1]
        out[:] = (last.x, last.y, last.theta, last.v, last.omega)
        if self._n == 0:
            return out
        idx = np.searchsorted(np.asarray(self._t1), times, side="right")
        live = idx < self._n
        i = idx[live]
        prev = np.array([(r.x, r.y, r.theta, r.v, r.omega, r.t) for r in self._rows[:-1]])[i]
        geo = np.array(
            [(p.k0, p.sg, p.length, 0.0 if p.spin is None else 1.0) for p in self._pieces]
        )[i]
        acc = np.asarray(self._acc)[i]
        tau = np.maximum(0.0, times[live] - prev[:, 5])
        spin = geo[:, 3] == 1.0
        rate = np.where(spin, prev[:, 4], prev[:, 3]) + acc * tau
        travel = tau * (np.where(spin, prev[:, 4], prev[:, 3]) + 0.5 * acc * tau)
        s = np.where(spin, 0.0, np.minimum(geo[:, 2], travel))
        x, y, th = advance_many(prev[:, 0], prev[:, 1], prev[:, 2], geo[:, 0], geo[:, 1], s)
        th = np.where(spin, prev[:, 2] + travel, th)
        v = np.where(spin, 0.0, rate)
        omega = np.where(spin, rate, rate * (geo[:, 0] + geo[:, 1] * s))
        out[live] = np.column_stack([x, y, th, v, omega])
        return out

    # -- stop and startup -------------------------------------------------------------------

    def insert_stop(self, t: float, model: RobotModel) -> Trajectory:
        """The trajectory cut at time t and ramped down to rest along the same geometry.

        Deceleration is a_max (γ_max during a point turn) from the state at t, so the
        stop takes v(t)²/(2 a_max) metres. The original profile reached its next rest
        with at most a_max, so the stop ends before it and obeys every speed cap.
        """
        if t >= self.t_end:
            return self
        i = max(0, bisect_right(self._t1, t))
        rows = list(self._rows[: i + 1])
        prev = self._rows[i]
        piece = self._pieces[i]
        x, y, th, v, omega = self.sample(max(t, prev.t))
        a, g = model.limits.a_max, model.limits.gamma_max
        if v * v / (2.0 * a) <= EPS and omega * omega / (2.0 * g) <= EPS:
            v = omega = 0.0  # already at rest to within a picometre
        tau = max(0.0, t - prev.t)
        kind = self._rows[i + 1].kind
        if tau > 0.0:  # the part of row i+1 already driven
            done = (
                Piece(spin=th - prev.theta)
                if piece.spin is not None
                else Piece(piece.k0, piece.sg, min(piece.length, tau * 0.5 * (prev.v + v)))
            )
            rows.append(
                make_row(
                    len(rows), kind, (prev.x, prev.y, prev.theta), done, v, omega, prev.t + tau
                )
            )
        x, y, th, t_now = rows[-1].x, rows[-1].y, rows[-1].theta, rows[-1].t
        if piece.spin is not None:
            if omega != 0.0:
                turn = math.copysign(omega * omega / (2.0 * g), omega)
                rows.append(
                    make_row(
                        len(rows),
                        "stop",
                        (x, y, th),
                        Piece(spin=turn),
                        0.0,
                        0.0,
                        t_now + abs(omega) / g,
                    )
                )
            return Trajectory(rows)
        left = v * v / (2.0 * a)
        s_in = min(piece.length, tau * 0.5 * (prev.v + v)) if tau > 0.0 else 0.0
        k = i
        while v > 0.0 and k < self._n and self._pieces[k].spin is None:
            p = self._pieces[k]
            k0 = p.k0 + p.sg * s_in
            take = min(left, p.length - s_in)
            if k + 1 >= self._n or self._pieces[k + 1].spin is not None:
                take = left  # the last move piece before rest: finish the ramp here
            v1 = 0.0 if take >= left else math.sqrt(max(0.0, v * v - 2.0 * a * take))
            if take > 0.0:
                rows.append(
                    make_row(
                        len(rows),
                        "stop",
                        (x, y, th),
                        Piece(k0, p.sg, take),
                        v1,
                        v1 * (k0 + p.sg * take),
                        t_now + (v - v1) / a,
                    )
                )
                x, y, th, t_now = rows[-1].x, rows[-1].y, rows[-1].theta, rows[-1].t
            left -= take
            v = v1
            k += 1
            s_in = 0.0
        return Trajectory(rows)

    def rest_until(self, t: float) -> Trajectory:
        """This trajectory, standing at its end until time t (a dwell row of length 0)."""
        if t <= self.t_end:
            return self
        last = self._rows[-1]
        if last.v != 0.0 or last.omega != 0.0:
            raise TrajectoryError("rest_until: the trajectory does not end at rest")
        dwell = make_row(len(self._rows), "stop", self.end_pose, Piece(), 0.0, 0.0, t)
        return Trajectory([*self._rows, dwell])

    def then(self, other: Trajectory) -> Trajectory:
        """This trajectory followed by ``other``, which must start at this one's end, at rest."""
        end, start = self._rows[-1], other.table[0]
        gap = math.hypot(end.x - start.x, end.y - start.y)
        apart = not same_point((end.x, end.y), (start.x, start.y))
        if apart or abs(end.theta - start.theta) > 1e-9 or abs(end.t - start.t) > 1e-9:
            raise TrajectoryError(
                f"cannot join: the next trajectory starts {gap:.3g} m, "
                f"{end.theta - start.theta:.3g} rad and "
                f"{start.t - end.t:.3g} s away from this end"
            )
        if end.v != 0.0 or end.omega != 0.0:
            raise TrajectoryError("cannot join: this trajectory does not end at rest")
        n = len(self._rows)
        tail = [
            Segment(n + j, r.type, r.kind, r.params, r.x, r.y, r.theta, r.v, r.omega, r.t)
            for j, r in enumerate(other.table[1:])
        ]
        return Trajectory([*self._rows, *tail])

    def startup(self, points_xy: np.ndarray, model: RobotModel, **options) -> Trajectory:
        """From this trajectory's final rest onto a new path (after :meth:`insert_stop`).

        ``points_xy`` is the revised path after the stopped pose (leave out the
        planner's cell the robot stands in); it is led from the stopped pose, the
        ramp up from rest is marked ``startup``, and the result is continuous in
        position, heading and speed. ``options`` go to :func:`trajectory_from_path`.
        """
        x, y, th = self.end_pose
        points = np.vstack([[x, y], np.asarray(points_xy, dtype=float).reshape(-1, 2)])
        new = trajectory_from_path(points, model, start_theta=th, t0=self.t_end, **options)
        rows = list(new.table)
        for j in range(1, len(rows)):
            prev, r = rows[j - 1], rows[j]
            spinning = r.type == ARC and r.params[2] == 0.0
            if not spinning and r.v <= prev.v:
                break
            rows[j] = Segment(
                r.seg, r.type, "startup", r.params, r.x, r.y, r.theta, r.v, r.omega, r.t
            )
        return self.then(Trajectory(rows))

    # -- import and export ------------------------------------------------------------------

    def to_records(self) -> list[list]:
        """Rows as lists in :data:`COLUMNS` order (the bus payload; msgpack-able)."""
        return [r.as_list() for r in self._rows]

    @classmethod
    def from_records(cls, records: Sequence[Sequence]) -> Trajectory:
        """Inverse of :meth:`to_records`; raise TrajectoryError naming a bad row."""
        rows = []
        for i, rec in enumerate(records):
            if len(rec) != len(COLUMNS):
                raise TrajectoryError(
                    f"row {i}: expected {len(COLUMNS)} fields "
                    f"({','.join(COLUMNS)}), found {len(rec)}"
                )
            try:
                seg, typ, kind = int(rec[0]), int(rec[1]), str(rec[2])
                nums = [float(v) for v in rec[3:]]
            except (TypeError, ValueError) as exc:
                raise TrajectoryError(f"row {i}: {exc}") from None
            rows.append(Segment(seg, typ, kind, tuple(nums[:4]), *nums[4:]))
        return cls(rows)

    def to_csv(self) -> str:
        """The table as CSV with a header; floats in shortest round-trip form."""
        out = io.StringIO()
        writer = csv.writer(out, lineterminator="\n")
        writer.writerow(COLUMNS)
        for rec in self.to_records():
            writer.writerow([repr(v) if isinstance(v, float) else v for v in rec])
        return out.getvalue()

    @classmethod
    def from_csv(cls, text: str) -> Trajectory:
        """Parse :meth:`to_csv` output."""
        reader = csv.reader(io.StringIO(text))
        header = next(reader, None)
        if header is None or tuple(header) != COLUMNS:
            raise TrajectoryError(f"CSV header must be {','.join(COLUMNS)}; found {header}")
        return cls.from_records(list(reader))

    def to_json(self) -> str:
        """The table as JSON: ``{"version", "columns", "rows"}``."""
        return json.dumps(
            {"version": FORMAT_VERSION, "columns": list(COLUMNS), "rows": self.to_records()}
        )

    @classmethod
    def from_json(cls, text: str) -> Trajectory:
        """Parse :meth:`to_json` output."""
        try:
            doc = json.loads(text)
            ok = doc.get("version") == FORMAT_VERSION and tuple(doc.get("columns", ())) == COLUMNS
        except (json.JSONDecodeError, AttributeError) as exc:
            raise TrajectoryError(f"not a trajectory JSON document: {exc}") from None
        if not ok:
            raise TrajectoryError(
                f"expected version {FORMAT_VERSION} and columns {','.join(COLUMNS)}"
            )
        return cls.from_records(doc["rows"])

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Trajectory) and self._rows == other._rows

    def __hash__(self) -> int:
        return hash(self._rows)

    def __repr__(self) -> str:
        return (
            f"Trajectory({self._n} segments, {self.length:.3f} m, {self.duration:.3f} s "
            f"from t={self.t_start:g})"
        )


# ----------------------------------------------------------------------------------------------
# Path → waypoints


def trajectory_from_path(
    points_xy: np.ndarray,
    model: RobotModel,
    *,
    start_theta: float,
    goal_theta: float | None = None,
    t0: float = 0.0,
    slow_zone_fn: PointTest | None = None,
    rough_fn: PointTest | None = None,
    speed_fn: PointTest | None = None,
    forbidden_fn: PointTest | None = None,
    tolerance: float | None = None,
    headroom: float = 0.8,
    lead: Sequence[Segment] = (),
) -> Trajectory:
    """Time-optimal smooth trajectory along a path, from rest at its start to rest at its end.

    Args:
        points_xy: (N, 2) path in world metres; the first point is the start position.
        model: the robot (limits, safe speeds, track width).
        start_theta: heading at the start; the robot turns in place onto the path.
        goal_theta: if given, a final point turn to this heading at the goal.
        t0: time of the start row.
        slow_zone_fn: where |v| ≤ v_I (within δ of grown prohibited space).
        rough_fn: rough patches, where |ω| ≤ ω_I.
        speed_fn: the operator's speed limits, m/s at each point (inf where none).
        forbidden_fn: where the smoothed curve may not go, a grid of cells no smaller
            than tolerance/4 (the curve is checked at that step, see :func:`touching`).
        tolerance: how far a dropped path point may lie from the chord; default half
            the median spacing of the path points.
        headroom: the reference uses this fraction of each limit of (3), leaving the
            feedback law room to catch up (a reference at v_max cannot be caught).
        lead: rows of a moving reference to go on from (replanning on the move): the
            path starts at the last row's pose and speed, its first chord (along that
            heading) is kept, and :class:`~cams.motion.profile.TooFast` says when the
            speed cannot be carried onto the new path.
    """
    pts = np.asarray(points_xy, dtype=float)
    if pts.ndim != 2 or pts.shape[1] != 2 or len(pts) == 0 or not np.isfinite(pts).all():
        raise ValueError(
            f"points_xy must be a non-empty (N, 2) array of finite numbers; found shape {pts.shape}"
        )
    if not 0.0 < headroom <= 1.0:
        raise ValueError(f"headroom must be in (0, 1]; found {headroom}")
    model = with_headroom(model, headroom)
    if tolerance is None:
        steps = np.hypot(*np.diff(pts, axis=0).T)
        steps = steps[steps > 0.0]
        tolerance = 0.5 * float(np.median(steps)) if len(steps) else 1.0
    step = tolerance / 4.0
    wps = waypoints(pts[1 if lead else 0 :], tolerance, forbidden_fn=forbidden_fn, step=step)
    if lead:
        wps = np.vstack([pts[:1], wps])
    pieces = (
        pieces_along(wps, start_theta, model, forbidden_fn=forbidden_fn, step=step)
        if len(wps) > 1
        else []
    )
    pose = (float(pts[0, 0]), float(pts[0, 1]), float(start_theta))
    if goal_theta is not None:
        final = start_theta + sum(
            p.spin if p.spin is not None else p.length * (p.k0 + 0.5 * p.sg * p.length)
            for p in pieces
        )
        turn = wrap_angle(goal_theta - final)
        if abs(turn) > EPS:
            pieces.append(Piece(spin=turn))
    rows = list(lead) or [
        Segment(0, LINE, "start", (0.0, 0.0, 0.0, 0.0), *pose, 0.0, 0.0, float(t0))
    ]
    if pieces:
        v0 = rows[-1].v
        timed_rows(rows, pose, pieces, model, step, slow_zone_fn, rough_fn, speed_fn, v0=v0)
    return Trajectory(rows)
