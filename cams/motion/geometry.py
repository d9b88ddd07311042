"""Path shape (DESIGN §4, paper §III-B): waypoints, corner fillets, region tests.

Ramer–Douglas–Peucker reduces a planner path to waypoints whose chords stay out
of the forbidden mask; every corner becomes a clothoid–arc–clothoid fillet (or
a point turn where no fillet is safe).
"""

from __future__ import annotations

import math

import numpy as np

from cams.config.robot_model import RobotModel
from cams.motion.segments import (
    EPS,
    Piece,
    PointTest,
    chain,
    piece_starts,
    samples_along,
    wrap_angle,
)

_U_TURN = math.radians(170.0)  # sharper corners are point turns: a fillet's set-back explodes
_CORNERS = np.array([(-1.0, -1.0), (-1.0, 1.0), (1.0, -1.0), (1.0, 1.0)])


def grid_lookup(
    mask: np.ndarray,
    resolution: float,
    origin: tuple[float, float] = (0.0, 0.0),
    *,
    outside: bool | float = False,
) -> PointTest:
    """Region test from a bool grid: a point takes the value of its nearest sample.

    ``outside`` is the answer off the grid (True for a forbidden mask: leaving the
    map is not allowed). A float grid (speed caps) gives its values, not bools.
    """
    mask = np.asarray(mask, dtype=float if np.asarray(mask).dtype.kind == "f" else bool)
    h, w = mask.shape
    x0, y0 = origin

    def test(xy: np.ndarray) -> np.ndarray:
        col = np.floor((xy[:, 0] - x0) / resolution + 0.5)  # as Terrain.world_to_cell
        row = np.floor((xy[:, 1] - y0) / resolution + 0.5)
        inside = (row >= 0) & (row < h) & (col >= 0) & (col < w)
        out = np.full(len(xy), outside, dtype=mask.dtype)
        out[inside] = mask[row[inside].astype(np.intp), col[inside].astype(np.intp)]
        return out

    return test


def touching(forbidden_fn: PointTest, points: np.ndarray, step: float) -> np.ndarray:
    """Per sample of a curve sampled every ``step``: may the curve touch a forbidden cell there?

    Each sample stands for the square of half-side step/2 around it, which holds
    every curve point within step/2; a grid cell (side ≥ step) meeting that square
    contains one of its corners, so testing the four corners misses no cell.
    """
    h = 0.5 * step
    corners = (points[None, :, :] + _CORNERS[:, None, :] * h).reshape(-1, 2)
    return forbidden_fn(corners).reshape(4, len(points)).any(axis=0)


def chord_blocked(a: np.ndarray, b: np.ndarray, forbidden_fn: PointTest, step: float) -> bool:
    """Whether the segment a→b touches the forbidden region."""
    n = max(2, math.ceil(math.dist(a, b) / step) + 1)
    f = np.linspace(0.0, 1.0, n)[:, None]
    return bool(touching(forbidden_fn, a + f * (b - a), step).any())


def waypoints(
    points_xy: np.ndarray,
    tolerance: float,
    *,
    forbidden_fn: PointTest | None = None,
    step: float | None = None,
) -> np.ndarray:
    """Reduce a path to waypoints: drop points within ``tolerance`` of the chord (RDP).

    A chord is accepted only if it stays clear of ``forbidden_fn`` (sampled every
    ``step``, default tolerance/4); consecutive path points are always accepted.
    Returns the kept points, an (K, 2) array with the first and last point.
    """
    pts = np.asarray(points_xy, dtype=float).reshape(-1, 2)
    keep = np.ones(len(pts), dtype=bool)
    if len(pts) > 1:  # exact duplicates carry no direction
        keep[1:] = np.any(np.diff(pts, axis=0) != 0.0, axis=1)
        pts = pts[keep]
    if len(pts) <= 2:
        return pts
    step = step if step is not None else tolerance / 4.0
    keep = np.zeros(len(pts), dtype=bool)
    keep[[0, -1]] = True
    stack = [(0, len(pts) - 1)]
    while stack:
        i, j = stack.pop()
        if j - i < 2:
            continue
        a, b = pts[i], pts[j]
        d = b - a
        norm = math.hypot(*d)
        rel = pts[i + 1 : j] - a
        if norm > 0.0:
            dev = np.abs(rel[:, 0] * d[1] - rel[:, 1] * d[0]) / norm
        else:
            dev = np.hypot(rel[:, 0], rel[:, 1])
        k = int(np.argmax(dev))
        if dev[k] <= tolerance and (
            forbidden_fn is None or not chord_blocked(a, b, forbidden_fn, step)
        ):
            continue
        m = i + 1 + k
        keep[m] = True
        stack.extend([(i, m), (m, j)])
    return pts[keep]


def _fillet(delta: float, kappa: float, sigma: float) -> tuple[list[Piece], float, float]:
    """Symmetric clothoid–arc–clothoid turning by ``delta``: pieces, set-back, peak curvature.

    The set-back is the distance from the corner to where the fillet leaves (and
    rejoins) the polyline.
    """
    sgn, turn = math.copysign(1.0, delta), abs(delta)
    kp = min(math.sqrt(turn * sigma), kappa)
    lc = kp / sigma
    arc = max(0.0, turn - kp * kp / sigma) / kp
    pieces = [Piece(0.0, sgn * sigma, lc)]
    if arc > 0.0:
        pieces.append(Piece(sgn * kp, 0.0, arc))
    pieces.append(Piece(sgn * kp, -sgn * sigma, lc))
    xe, ye, _ = chain((0.0, 0.0, 0.0), pieces)
    return pieces, xe - ye / math.tan(delta), kp


def _scaled(pieces: list[Piece], m: float) -> list[Piece]:
    """The fillet shrunk by m: curvature × m, sharpness × m², length / m."""
    return [Piece(p.k0 * m, p.sg * m * m, p.length / m) for p in pieces]


def pieces_along(
    wps: np.ndarray,
    start_theta: float,
    model: RobotModel,
    *,
    forbidden_fn: PointTest | None,
    step: float,
) -> list[Piece]:
    """Lines, fillets and point turns through the waypoints, starting at heading start_theta."""
    lim = model.limits
    kappa = 0.5 * lim.omega_max / lim.v_max  # half of ω_max at cruise: headroom for feedback
    sigma = lim.gamma_max / (2.0 * lim.v_max**2)  # v² σ ≤ γ_max / 2 at full speed
    kappa_cap = 4.0 / model.geometry.track_width  # tighter fillets become point turns
    d = np.diff(wps, axis=0)
    seg_len = np.hypot(d[:, 0], d[:, 1])
    heading = np.arctan2(d[:, 1], d[:, 0])
    n = len(seg_len)
    deltas = [wrap_angle(heading[i + 1] - heading[i]) for i in range(n - 1)]
    fillets: list[tuple[list[Piece], float, float] | None] = []
    for delta in deltas:
        fillets.append(
            None if abs(delta) > _U_TURN or abs(delta) < EPS else _fillet(delta, kappa, sigma)
        )
    base = [0.0] + [f[1] if f else 0.0 for f in fillets] + [0.0]  # set-backs at every waypoint

    corners: list[tuple[list[Piece], float] | None] = [None] * len(fillets)
    scale = {}  # corner → shrink factor m, until its fillet is placed or given up
    for c, f in enumerate(fillets, start=1):
        if f is not None:
            t0 = f[1]
            allowed = min(
                seg_len[c - 1] * t0 / (base[c - 1] + t0), seg_len[c] * t0 / (t0 + base[c + 1])
            )
            scale[c] = max(1.0, t0 / allowed) if allowed > 0.0 else math.inf
    while scale:  # check every pending fillet in one batch; shrink the ones that touch
        scale = {c: m for c, m in scale.items() if fillets[c - 1][2] * m <= kappa_cap}
        placed = {}
        for c, m in scale.items():
            pieces, t0, _ = fillets[c - 1]
            entry = wps[c] - (t0 / m) * d[c - 1] / seg_len[c - 1]
            placed[c] = (_scaled(pieces, m), t0 / m, (entry[0], entry[1], heading[c - 1]))
        if not placed:
            break
        owner = np.repeat(list(placed), [len(p[0]) for p in placed.values()])
        pieces = [q for p in placed.values() for q in p[0]]
        starts = [st for p in placed.values() for st in piece_starts(p[2], p[0])]
        xy, _, rep = samples_along(starts, pieces, step)
        bad = (
            set(owner[rep[touching(forbidden_fn, xy, step)]].tolist())
            if forbidden_fn is not None
            else set()
        )
        for c, (shrunk, setback, _) in placed.items():
            if c not in bad:
                corners[c - 1] = (shrunk, setback)
        scale = {c: 2.0 * scale[c] for c in bad}

    out: list[Piece] = []
    first = wrap_angle(heading[0] - start_theta)
    if abs(first) > EPS:
        out.append(Piece(spin=first))
    for i in range(n):
        back_in = corners[i - 1][1] if i > 0 and corners[i - 1] else 0.0
        back_out = corners[i][1] if i < n - 1 and corners[i] else 0.0
        line = seg_len[i] - back_in - back_out
        if line > EPS:
            out.append(Piece(length=float(line)))
        if i < n - 1:
            corner = corners[i]
            out.extend(
                corner[0] if corner else [Piece(spin=deltas[i])] if abs(deltas[i]) >= EPS else []
            )
    return out


# ----------------------------------------------------------------------------------------------
# Velocity profile
