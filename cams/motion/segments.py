"""The pieces of a trajectory (DESIGN §4): line, arc, clothoid and point turn, and the table row.

A piece's heading is θ(s) = θ0 + κ0 s + σ s²/2 (line: κ0 = σ = 0; arc: σ = 0);
a :class:`Segment` is one row of the trajectory table. The rest of
:mod:`cams.motion` chains pieces into paths (:mod:`~cams.motion.geometry`), times
them (:mod:`~cams.motion.profile`) and samples them (:mod:`~cams.motion.trajectory`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

LINE, ARC, CLOTHOID = 0, 1, 2  # segment types of the paper's Table I (2 = spline: clothoid)
KINDS = ("start", "path", "stop", "startup")
COLUMNS = ("seg", "type", "kind", "p0", "p1", "p2", "p3", "x", "y", "theta", "v", "omega", "t")
FORMAT_VERSION = 1

PointTest = Callable[[np.ndarray], np.ndarray]
"""A region test: (M, 2) world points → (M,) bool."""

_GL_X, _GL_W = np.polynomial.legendre.leggauss(12)
_GL_U = (_GL_X + 1.0) / 2.0  # nodes on [0, 1]
_GL_H = _GL_W / 2.0  # weights on [0, 1]
_GL_PAIRS = tuple(zip(_GL_U.tolist(), _GL_H.tolist(), strict=True))
EPS = 1e-12


def same_point(a: Sequence[float], b: Sequence[float]) -> bool:
    """Whether two world points (x, y, ...) are one, up to rounding.

    1e-9 m, plus 1e-13 of the coordinates' size: a DEM's CRS coordinates (UTM
    northings of 5e6 m) carry float rounding of some 1e-9 m into a path's end.
    """
    scale = max(abs(a[0]), abs(a[1]), abs(b[0]), abs(b[1]))
    return math.dist(a[:2], b[:2]) <= 1e-9 + 1e-13 * scale


def wrap_angle(a: float) -> float:
    """Angle wrapped to (−π, π]."""
    return math.pi - (math.pi - a) % (2.0 * math.pi)


# ----------------------------------------------------------------------------------------------
# Geometry of one piece: heading θ(s) = θ0 + κ0 s + σ s²/2 (line: κ0 = σ = 0; arc: σ = 0).


def advance(x0: float, y0: float, th0: float, k0: float, sg: float, s: float) -> tuple:
    """Pose after arc length s along a piece.

    Lines and arcs in closed form; clothoids by 12-point Gauss–Legendre on ∫cos θ,
    ∫sin θ: within 1e-14 m for a piece turning up to 2.9 rad (fillet clothoids turn < 1.5).
    """
    if sg == 0.0:
        th = th0 + k0 * s
        if k0 == 0.0:
            return x0 + s * math.cos(th0), y0 + s * math.sin(th0), th0
        return (
            x0 + (math.sin(th) - math.sin(th0)) / k0,
            y0 - (math.cos(th) - math.cos(th0)) / k0,
            th,
        )
    cx = cy = 0.0
    for u, w in _GL_PAIRS:
        q = s * u
        th = th0 + q * (k0 + 0.5 * sg * q)
        cx += w * math.cos(th)
        cy += w * math.sin(th)
    return x0 + s * cx, y0 + s * cy, th0 + s * (k0 + 0.5 * sg * s)


def advance_many(x0, y0, th0, k0, sg, s) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`advance` over arrays of equal length, by quadrature for every piece type."""
    q = s[:, None] * _GL_U[None, :]
    th = th0[:, None] + q * (k0[:, None] + 0.5 * sg[:, None] * q)
    x = x0 + s * (np.cos(th) @ _GL_H)
    y = y0 + s * (np.sin(th) @ _GL_H)
    return x, y, th0 + s * (k0 + 0.5 * sg * s)


@dataclass(frozen=True)
class Piece:
    """A geometric piece before timing: a move (κ0, σ, length) or a point turn (angle)."""

    k0: float = 0.0
    sg: float = 0.0
    length: float = 0.0
    spin: float | None = None  # signed angle of a point turn, None for a move


# ----------------------------------------------------------------------------------------------
# The table


@dataclass(frozen=True)
class Segment:
    """One row of the trajectory table (DESIGN §4).

    Parameters by type: line (0) ``(dx, dy, 0, 0)``, the displacement (slope dy/dx);
    arc (1) ``(cx, cy, radius, sweep)``, radius 0 being a point turn; clothoid (2)
    ``(kappa0, sigma, length, 0)``, the curvature polynomial κ(s) = κ0 + σ s.
    The row starts where the previous row ends, at the previous row's (v, ω), and
    changes speed at constant rate until ``t``.
    """

    seg: int
    type: int
    kind: str
    params: tuple[float, float, float, float]
    x: float
    y: float
    theta: float
    v: float
    omega: float
    t: float

    def as_list(self) -> list:
        """The row in :data:`COLUMNS` order."""
        return [
            self.seg,
            self.type,
            self.kind,
            *self.params,
            self.x,
            self.y,
            self.theta,
            self.v,
            self.omega,
            self.t,
        ]


def make_row(
    seg: int, kind: str, pose: tuple, piece: Piece, v: float, omega: float, t: float
) -> Segment:
    """The table row for ``piece`` started at ``pose`` and ending with speed (v, ω) at t."""
    x0, y0, th0 = (float(c) for c in pose)
    v, omega, t = float(v), float(omega), float(t)
    if piece.spin is not None:
        spin = float(piece.spin)
        return Segment(seg, ARC, kind, (x0, y0, 0.0, spin), x0, y0, th0 + spin, 0.0, omega, t)
    x, y, th = chain((x0, y0, th0), [piece])
    if piece.sg != 0.0:
        typ, params = CLOTHOID, (piece.k0, piece.sg, piece.length, 0.0)
    elif piece.k0 != 0.0:
        r = 1.0 / abs(piece.k0)
        cx, cy = x0 - math.sin(th0) / piece.k0, y0 + math.cos(th0) / piece.k0
        typ, params = ARC, (cx, cy, r, piece.k0 * piece.length)
    else:
        typ, params = LINE, (x - x0, y - y0, 0.0, 0.0)
    params = tuple(float(p) for p in params)
    return Segment(seg, typ, kind, params, float(x), float(y), float(th), v, omega, t)


def piece_of(row: Segment) -> Piece:
    """Geometry of a row from its parameters alone."""
    p0, p1, p2, p3 = row.params
    if row.type == LINE:
        return Piece(length=math.hypot(p0, p1))
    if row.type == ARC:
        if p2 == 0.0:
            return Piece(spin=p3)
        return Piece(k0=math.copysign(1.0 / p2, p3), length=p2 * abs(p3))
    return Piece(k0=p0, sg=p1, length=p2)


@lru_cache(maxsize=4096)
def _clothoid_end(piece: Piece) -> tuple[float, float, float]:
    """End pose of a whole clothoid piece started at the origin heading +x.

    Independent of where the piece starts, so each fillet's quadrature runs once
    however often its pieces are chained.
    """
    return advance(0.0, 0.0, 0.0, piece.k0, piece.sg, piece.length)


def chain(pose: tuple, pieces: Sequence[Piece]) -> tuple:
    """Pose after driving ``pieces`` from ``pose``."""
    for p in pieces:
        if p.spin is not None:
            pose = (pose[0], pose[1], pose[2] + p.spin)
        elif p.sg == 0.0:
            pose = advance(*pose, p.k0, p.sg, p.length)
        else:
            dx, dy, turn = _clothoid_end(p)
            c, s = math.cos(pose[2]), math.sin(pose[2])
            pose = (pose[0] + c * dx - s * dy, pose[1] + s * dx + c * dy, pose[2] + turn)
    return pose


def piece_starts(pose: tuple, pieces: Sequence[Piece]) -> list[tuple]:
    """Start pose of each piece when driven one after another from ``pose``."""
    out = []
    for p in pieces:
        out.append(pose)
        pose = chain(pose, [p])
    return out


def samples_along(starts: Sequence[tuple], pieces: Sequence[Piece], step: float):
    """Points every ``step`` (ends included) along each piece from its start, in one pass.

    Returns (xy (M, 2), s (M,) arc length within the piece, piece index (M,)); a
    point turn or empty piece contributes its one point.
    """
    if not pieces:
        return np.empty((0, 2)), np.empty(0), np.empty(0, dtype=np.intp)
    geo = np.array(
        [
            (*st, p.k0, p.sg, 0.0 if p.spin is not None else p.length)
            for st, p in zip(starts, pieces, strict=True)
        ]
    )
    n = np.where(geo[:, 5] > 0.0, np.maximum(2, np.ceil(geo[:, 5] / step) + 1), 1).astype(np.intp)
    rep = np.repeat(np.arange(len(pieces)), n)
    first = np.concatenate([[0], np.cumsum(n)[:-1]])
    j = np.arange(len(rep)) - first[rep]
    s = geo[rep, 5] * j / np.maximum(n[rep] - 1, 1)
    g = geo[rep]
    x, y, _ = advance_many(g[:, 0], g[:, 1], g[:, 2], g[:, 3], g[:, 4], s)
    return np.column_stack([x, y]), s, rep
