"""The velocity profile (DESIGN §4): time-optimal under every limit of (3) and the safe speeds.

Along arc length the speed cap is piecewise constant (v_max, v_I in the slow
zone, the operator's limit in a zone it limits, ω_max/|κ|, ω_I/|κ| on rough
patches, √(γ_max / 2|σ|) on clothoids); a forward and a backward pass give the
trapezoidal profile from rest to rest, and point turns get their own trapezoid in ω.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from cams.config.robot_model import RobotModel
from cams.motion.segments import (
    EPS,
    Piece,
    PointTest,
    Segment,
    advance,
    make_row,
    piece_starts,
    samples_along,
)


class TooFast(ValueError):
    """The profile cannot start at the speed asked: it would have to brake harder than a_max."""


def with_headroom(model: RobotModel, headroom: float) -> RobotModel:
    """``model`` with every limit of (3) scaled by ``headroom``: room for the feedback law."""
    lim = model.limits
    return replace(
        model,
        limits=replace(
            lim,
            v_max=headroom * lim.v_max,
            omega_max=headroom * lim.omega_max,
            a_max=headroom * lim.a_max,
            gamma_max=headroom * lim.gamma_max,
        ),
    )


@dataclass
class _Interval:
    """A stretch of one move piece with constant speed cap and acceleration limit."""

    piece: int
    s0: float
    s1: float
    cap: float
    acc: float


def _intervals(
    pose: tuple,
    pieces: list[Piece],
    model: RobotModel,
    step: float,
    slow_zone_fn: PointTest | None,
    rough_fn: PointTest | None,
    speed_fn: PointTest | None = None,
) -> tuple[list[_Interval], list[tuple]]:
    """Cut the pieces into stretches of constant cap (region flags sampled every step).

    A gap between two samples takes the slow or rough cap if either end is in the
    region, and the lower of its ends' speed caps (``speed_fn``: m/s, inf where none).
    A point turn is one interval whose cap is ω_max or ω_I and whose
    acceleration is γ_max. Also returns the start pose of every piece.
    """
    lim, safe = model.limits, model.safety
    starts = piece_starts(pose, pieces)
    xy, s, rep = samples_along(starts, pieces, step)
    slow = slow_zone_fn(xy) if slow_zone_fn is not None else np.zeros(len(xy), bool)
    rough = rough_fn(xy) if rough_fn is not None else np.zeros(len(xy), bool)
    caps = np.empty((len(pieces), 3))  # base cap, cap on rough ground, acceleration
    for i, p in enumerate(pieces):
        kmax = max(abs(p.k0), abs(p.k0 + p.sg * p.length))
        base, acc = lim.v_max, lim.a_max
        if kmax > 0.0:
            base = min(base, lim.omega_max / kmax)
            acc = min(acc, lim.gamma_max / (kmax if p.sg == 0.0 else 2.0 * kmax))
        if p.sg != 0.0:
            base = min(base, math.sqrt(lim.gamma_max / (2.0 * abs(p.sg))))
        caps[i] = base, min(base, safe.omega_safe / kmax) if kmax > 0.0 else base, acc
    same = rep[:-1] == rep[1:]
    piece = rep[:-1][same]
    gap_slow, gap_rough = (slow[:-1] | slow[1:])[same], (rough[:-1] | rough[1:])[same]
    cap = np.where(gap_rough, caps[piece, 1], caps[piece, 0])
    cap = np.where(gap_slow, np.minimum(cap, safe.v_safe), cap)
    if speed_fn is not None:
        limit = speed_fn(xy)
        cap = np.minimum(cap, np.minimum(limit[:-1], limit[1:])[same])
    s0, s1 = s[:-1][same], s[1:][same]
    new = np.ones(len(piece), bool)
    new[1:] = (piece[1:] != piece[:-1]) | (cap[1:] != cap[:-1])
    first = np.flatnonzero(new)
    last = np.concatenate([first[1:], [len(piece)]])[: len(first)] - 1
    runs = [
        (int(piece[a]), float(s0[a]), float(s1[b]), float(cap[a]), float(caps[piece[a], 2]))
        for a, b in zip(first, last, strict=True)
    ]
    spins = [
        (i, 0.0, 0.0, safe.omega_safe if rough[rep == i][0] else lim.omega_max, lim.gamma_max)
        for i, p in enumerate(pieces)
        if p.spin is not None
    ]
    return [_Interval(*iv) for iv in sorted(runs + spins, key=lambda iv: iv[0])], starts


def _profile(intervals: list[_Interval], v0: float = 0.0) -> list[tuple[int, float, float, float]]:
    """Time-optimal phases (piece, s0, s1, v at s1) of a run of move intervals, from v0 to rest.

    Raises :class:`TooFast` if v0 is above the first cap or cannot brake in time.
    """
    n = len(intervals)
    w = [0.0] * (n + 1)
    w[0] = v0
    for j, iv in enumerate(intervals[:-1]):  # node caps, then forward and backward passes
        w[j + 1] = min(iv.cap, intervals[j + 1].cap)
    for j, iv in enumerate(intervals):
        w[j + 1] = min(w[j + 1], math.sqrt(w[j] ** 2 + 2.0 * iv.acc * (iv.s1 - iv.s0)))
    for j in range(n - 1, -1, -1):
        iv = intervals[j]
        w[j] = min(w[j], math.sqrt(w[j + 1] ** 2 + 2.0 * iv.acc * (iv.s1 - iv.s0)))
    if v0 > 0.0 and (not intervals or w[0] < v0 * (1.0 - 1e-12) or v0 > intervals[0].cap):
        raise TooFast(f"cannot go on at {v0:.3g} m/s: the path ahead asks for a harder brake")
    phases = []
    for j, iv in enumerate(intervals):
        ds, a = iv.s1 - iv.s0, iv.acc
        wa, wb = w[j], w[j + 1]
        peak = math.sqrt(min(iv.cap**2, 0.5 * (wa * wa + wb * wb) + a * ds))
        up = min(ds, max(0.0, (peak * peak - wa * wa) / (2.0 * a)))
        down = min(ds - up, max(0.0, (peak * peak - wb * wb) / (2.0 * a)))
        for s0, s1, v in (
            (iv.s0, iv.s0 + up, peak),
            (iv.s0 + up, iv.s1 - down, peak),
            (iv.s1 - down, iv.s1, wb),
        ):
            if s1 - s0 > EPS:
                phases.append((iv.piece, s0, s1, v))
    return phases


def _spin_phases(angle: float, cap: float, gamma: float) -> list[tuple[float, float]]:
    """Trapezoid in ω for a point turn: (signed angle, ω at end) of each phase."""
    turn, sgn = abs(angle), math.copysign(1.0, angle)
    peak = min(cap, math.sqrt(turn * gamma))
    ramp = peak * peak / (2.0 * gamma)
    out = [(sgn * ramp, sgn * peak)]
    if turn - 2.0 * ramp > EPS:
        out.append((sgn * (turn - 2.0 * ramp), sgn * peak))
    out.append((sgn * ramp, 0.0))
    return out


def timed_rows(
    rows: list[Segment],
    pose: tuple,
    pieces: list[Piece],
    model: RobotModel,
    step: float,
    slow_zone_fn: PointTest | None,
    rough_fn: PointTest | None,
    speed_fn: PointTest | None = None,
    v0: float = 0.0,
) -> None:
    """Append one row per constant-acceleration phase of ``pieces`` to ``rows``.

    The first run of move pieces starts at speed ``v0`` (rows[-1]'s, when joining a
    moving reference); :class:`TooFast` if it cannot.
    """
    intervals, starts = _intervals(pose, pieces, model, step, slow_zone_fn, rough_fn, speed_fn)
    run: list[_Interval] = []
    speed = [v0]  # the speed the next run starts at

    def flush() -> None:
        v0, speed[0] = speed[0], 0.0
        if not run and v0 > 0.0:
            raise TooFast(f"cannot turn in place at {v0:.3g} m/s")
        for piece_i, s0, s1, v in _profile(run, v0):
            p = pieces[piece_i]
            where = advance(*starts[piece_i], p.k0, p.sg, s0) if s0 > 0.0 else starts[piece_i]
            sub = Piece(p.k0 + p.sg * s0, p.sg, s1 - s0)
            t = rows[-1].t + 2.0 * (s1 - s0) / (v0 + v)
            omega = v * (sub.k0 + sub.sg * sub.length)
            rows.append(make_row(len(rows), "path", where, sub, v, omega, t))
            v0 = v
        run.clear()

    for iv in intervals:
        p = pieces[iv.piece]
        if p.spin is None:
            run.append(iv)
            continue
        flush()
        for angle, omega in _spin_phases(p.spin, iv.cap, iv.acc):
            t = rows[-1].t + 2.0 * abs(angle) / (abs(rows[-1].omega) + abs(omega))
            rows.append(
                make_row(
                    len(rows),
                    "path",
                    (rows[-1].x, rows[-1].y, rows[-1].theta),
                    Piece(spin=angle),
                    0.0,
                    omega,
                    t,
                )
            )
    flush()
