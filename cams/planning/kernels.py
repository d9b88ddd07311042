"""Compiled inner loops of the grid planners: two open lists, A*, and D* Lite.

Everything here works on flat arrays so numba can compile it (``cache=True``,
so only the first run on a machine pays the compile time). Cells are flat
indices ``row * W + col``; the edge-cost array ``cost`` has shape (8, H, W) in
the direction order of :data:`cams.planning.DIRECTIONS`, so the step in
direction ``d`` is ``(DR[d], DC[d])`` and its reverse is direction ``7 - d``.

The binary heap (:mod:`cams.planning.heap`) keys A* on (f, h) and D* Lite on
(k1, k2) of Koenig & Likhachev (2002). When every step costs something, A*
instead uses a ring of buckets (:func:`astar_buckets`), O(1) per operation, on
a cell-major copy of the costs (:func:`by_cell`), because corner to corner it
expands nearly every cell and then memory traffic, not the queue, sets the pace.

Public entry points are called only by :mod:`cams.planning`, which validates
their inputs.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from cams.planning.heap import Array, heap_remove, heap_set, sift_down, sift_up

DR = np.array([-1, -1, -1, 0, 0, 1, 1, 1], dtype=np.int64)
DC = np.array([-1, 0, 1, -1, 1, -1, 0, 1], dtype=np.int64)
SQRT2_M1 = math.sqrt(2.0) - 1.0


# ---------------------------------------------------------------- shared helpers
@njit(cache=True, inline="always")
def octile(a: int, b: int, width: int, scale: float) -> float:
    """Admissible, consistent estimate: ``scale`` × octile distance in cells."""
    dr = abs(a // width - b // width)
    dc = abs(a % width - b % width)
    if dr > dc:
        return scale * (dr + SQRT2_M1 * dc)
    return scale * (dc + SQRT2_M1 * dr)


# ---------------------------------------------------------------- A*
@njit(cache=True, inline="always")
def _octile_rc(dr: int, dc: int, scale: float) -> float:
    dr, dc = abs(dr), abs(dc)
    if dr > dc:
        return scale * (dr + SQRT2_M1 * dc)
    return scale * (dc + SQRT2_M1 * dr)


@njit(cache=True)
def astar(cost: Array, start: int, goal: int, scale: float) -> tuple[Array, float, int]:
    """A* from ``start`` to ``goal`` (flat indices) on the (8, H, W) edge costs.

    Returns (cells as flat indices from start to goal, cost, expanded); an empty
    cell array means the goal is unreachable.
    """
    height, width = cost.shape[1], cost.shape[2]
    n = height * width
    pad = width + 1  # g and pos are padded so off-grid neighbours read an inf, no bounds test
    g_pad = np.full(n + 2 * pad, np.inf)
    g = g_pad[pad : pad + n]
    came = np.full(n, -1, dtype=np.int8)  # arrival direction
    pos_pad = np.full(n + 2 * pad, -1, dtype=np.int32)
    pos = pos_pad[pad : pad + n]  # heap slot; -1 not queued, -2 closed
    nodes = np.empty(n, dtype=np.int32)
    k1 = np.empty(n)
    k2 = np.empty(n)
    flat = cost.reshape(8, n)
    gr, gc = goal // width, goal % width
    g[start] = 0.0
    h0 = _octile_rc(start // width - gr, start % width - gc, scale)
    sift_up(nodes, k1, k2, pos, 0, start, h0, h0)
    size = 1
    expanded = 0
    found = False
    while size > 0:
        u = np.int64(nodes[0])
        size -= 1
        if size > 0:
            sift_down(nodes, k1, k2, pos, size, 0, nodes[size], k1[size], k2[size])
        pos[u] = -2  # closed: never queued again
        expanded += 1
        if u == goal:
            found = True
            break
        r = u // width
        c = u - r * width
        gu = g[u]
        for d in range(8):  # off-grid moves cost inf (the caller guarantees it)
            v = u + DR[d] * width + DC[d]
            gv = gu + flat[d, u]
            if gv < g_pad[v + pad]:
                i = pos[v]
                if i == -2:
                    continue
                g[v] = gv
                came[v] = d
                h = _octile_rc(r + DR[d] - gr, c + DC[d] - gc, scale)
                if i < 0:
                    i = size
                    size += 1
                sift_up(nodes, k1, k2, pos, i, v, gv + h, h)
    if not found:
        return np.empty(0, dtype=np.int64), np.inf, expanded
    return trace_back(came, start, goal, width), g[goal], expanded


BUCKETS = 1 << 16  # ring slots of the bucket queue
OVERFLOW = -1.0  # cost returned by astar_buckets when its queue cannot hold the search


def by_cell(cost: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The (8, H, W) costs cell-major on a grid padded with ``inf``; each direction's minimum.

    Row ``(r + 1) * (W + 2) + c + 1`` holds the 8 out-edges of cell (r, c), so an
    expansion reads one cache line instead of eight, and the border needs no
    bounds test. The minima (NaN if any cost is NaN) come from the same pass;
    the array is allocated by numpy, which backs it with huge pages.
    """
    rows, cols = cost.shape[1], cost.shape[2]
    out = np.empty(((rows + 2) * (cols + 2), 8))
    return out, _gather(cost, out)


@njit(cache=True)
def _gather(cost: Array, out: Array) -> Array:
    """Fill ``out`` for :func:`by_cell`; return the minimum of each direction."""
    rows, cols = cost.shape[1], cost.shape[2]
    wide = cols + 2
    lowest = np.full(8, np.inf)
    out[:wide] = np.inf
    out[(rows + 1) * wide :] = np.inf
    for r in range(rows):
        base = (r + 1) * wide + 1
        out[base - 1] = np.inf
        out[base + cols] = np.inf
        for c in range(cols):
            for d in range(8):
                x = cost[d, r, c]
                out[base + c, d] = x
                if x < lowest[d] or x != x:  # a NaN gets in and stays
                    lowest[d] = x
    return lowest


def astar_buckets(
    cost: np.ndarray,
    start: int,
    goal: int,
    scale: float,
    width: float,
    cells: np.ndarray | None = None,
) -> tuple[Array, float, int]:
    """A* whose open list is a ring of buckets ``width`` wide (Dinitz's rule).

    Valid when every reduced edge cost c(u, v) - h(u) + h(v) is at least
    ``width``: then every cell in the lowest non-empty bucket is final, so a
    bucket is emptied in any order and each queue operation is O(1). Same
    returns as :func:`astar`, except cost :data:`OVERFLOW` when one step spans
    more than the ring or the entries (3 per cell) run out; then use :func:`astar`.
    ``cells`` is ``by_cell(cost)[0]`` if the caller already has it.
    """
    rows, cols = cost.shape[1], cost.shape[2]
    if cells is None:
        cells = by_cell(cost)[0]
    g = np.full(len(cells), np.inf)  # numpy allocations: huge pages, fewer page faults
    head = np.full(BUCKETS, -1, dtype=np.int32)
    entries = np.empty(2 * (3 * rows * cols + 16), dtype=np.int32)
    return _bucket_search(cells, cols, start, goal, scale, width, g, head, entries)


@njit(cache=True)
def _bucket_search(
    cells: Array,
    cols: int,
    start: int,
    goal: int,
    scale: float,
    width: float,
    g: Array,
    head: Array,
    entries: Array,
) -> tuple[Array, float, int]:
    """The search of :func:`astar_buckets` on the padded cell-major costs.

    A cell's g turns negative (exactly -g) once it is expanded: that is the
    closed flag, it stops any re-push, and the path is read back from g.
    Entries are (cell, next entry in the bucket) pairs.
    """
    wide = cols + 2
    cap = len(entries) // 2
    offs = DR * wide + DC
    s = (start // cols + 1) * wide + start % cols + 1
    t = (goal // cols + 1) * wide + goal % cols + 1
    tr, tc = t // wide, t % wide
    g[s] = 0.0
    per = 1.0 / width
    k = np.int64(_octile_rc(s // wide - tr, s % wide - tc, scale) * per)
    entries[0], entries[1] = s, -1
    head[k & (BUCKETS - 1)] = 0
    used = 1
    live = 1
    expanded = 0
    while live > 0:
        slot = k & (BUCKETS - 1)
        e = head[slot]
        if e < 0:
            k += 1
            continue
        head[slot] = entries[2 * e + 1]
        live -= 1
        u = np.int64(entries[2 * e])
        gu = g[u]
        if gu < 0.0:  # already expanded
            continue
        g[u] = -gu
        expanded += 1
        if u == t:
            return _descend(cells, g, wide, s, t, cols), gu, expanded
        r = u // wide
        c = u - r * wide
        for d in range(8):  # off-grid moves cost inf (the caller guarantees it)
            v = u + offs[d]
            gv = gu + cells[u, d]
            if gv < g[v]:
                g[v] = gv
                b = max(np.int64((gv + _octile_rc(r + DR[d] - tr, c + DC[d] - tc, scale)) * per), k)
                if b - k >= BUCKETS or used == cap:
                    return np.empty(0, dtype=np.int64), OVERFLOW, expanded
                slot = b & (BUCKETS - 1)
                entries[2 * used], entries[2 * used + 1] = v, head[slot]
                head[slot] = used
                used += 1
                live += 1
    return np.empty(0, dtype=np.int64), np.inf, expanded


@njit(cache=True)
def _descend(cells: Array, g: Array, wide: int, s: int, t: int, cols: int) -> Array:
    """Cells start → goal (unpadded flat indices), read back from |g|.

    Each step goes to a neighbour p with |g(p)| + c(p, v) == |g(v)| exactly: the
    cell that last lowered g(v) is one, and g strictly falls (every step costs
    > 0), so the walk ends at the start on a path of cost g(goal).
    """
    out = np.empty(len(g), dtype=np.int64)
    count = 0
    v = t
    while True:
        out[count] = (v // wide - 1) * cols + v % wide - 1
        count += 1
        if v == s:
            break
        gv = abs(g[v])
        for d in range(8):
            p = v - DR[d] * wide - DC[d]
            if abs(g[p]) + cells[p, d] == gv:
                v = p
                break
    return out[count - 1 :: -1].copy()


@njit(cache=True)
def trace_back(came: Array, start: int, goal: int, width: int) -> Array:
    """Follow the arrival directions back from ``goal``; cells start → goal."""
    count = 1
    v = goal
    while v != start:
        d = came[v]
        v -= DR[d] * width + DC[d]
        count += 1
    out = np.empty(count, dtype=np.int64)
    v = goal
    for i in range(count - 1, -1, -1):
        out[i] = v
        if i:
            d = came[v]
            v -= DR[d] * width + DC[d]
    return out


# ---------------------------------------------------------------- D* Lite
# State of one D* Lite search (held by cams.planning.DStarLite): g, rhs (n,)
# float; heap slots nodes (n,) int32, k1, k2 (n,) float; pos (n,) int32; size (1,).


KEY_SLACK = 1e-9  # relative: a queue key this close to the start's counts as no larger


@njit(cache=True)
def _best_successor(cost: Array, g: Array, u: int, height: int, width: int) -> tuple[float, int]:
    """Minimum over successors s' of c(u, s') + g(s'), and the direction reaching it."""
    r, c = u // width, u % width
    best = np.inf
    best_d = -1
    for d in range(8):
        rr, cc = r + DR[d], c + DC[d]
        if rr < 0 or rr >= height or cc < 0 or cc >= width:
            continue
        v = cost[d, r, c] + g[rr * width + cc]
        if v < best:
            best = v
            best_d = d
    return best, best_d


@njit(cache=True)
def _update_vertex(
    g: Array,
    rhs: Array,
    nodes: Array,
    k1: Array,
    k2: Array,
    pos: Array,
    size: Array,
    u: int,
    start: int,
    km: float,
    scale: float,
    width: int,
) -> None:
    if g[u] != rhs[u]:
        m = min(g[u], rhs[u])
        heap_set(nodes, k1, k2, pos, size, u, m + octile(start, u, width, scale) + km, m)
    elif pos[u] >= 0:
        heap_remove(nodes, k1, k2, pos, size, u)


@njit(cache=True)
def dstar_reset(
    g: Array,
    rhs: Array,
    nodes: Array,
    k1: Array,
    k2: Array,
    pos: Array,
    size: Array,
    start: int,
    goal: int,
    scale: float,
    width: int,
) -> None:
    """Initialize(): everything unknown, the goal queued with rhs 0 (k_m = 0)."""
    g[:] = np.inf
    rhs[:] = np.inf
    pos[:] = -1
    size[0] = 0
    rhs[goal] = 0.0
    heap_set(nodes, k1, k2, pos, size, goal, octile(start, goal, width, scale), 0.0)


@njit(cache=True)
def dstar_compute(
    cost: Array,
    g: Array,
    rhs: Array,
    nodes: Array,
    k1: Array,
    k2: Array,
    pos: Array,
    size: Array,
    start: int,
    goal: int,
    km: float,
    scale: float,
) -> int:
    """ComputeShortestPath() of optimized D* Lite; returns cells expanded."""
    height, width = cost.shape[1], cost.shape[2]
    expanded = 0
    while size[0] > 0:
        ms = min(g[start], rhs[start])
        s1 = ms + km  # h(start, start) = 0
        top = nodes[0]
        # keys that tie with the start's in exact arithmetic (common on even ground)
        # may come out a few ulps above it; expanding them too keeps the answer exact
        slack = KEY_SLACK * max(1.0, abs(s1)) if s1 < np.inf else 0.0
        if not (k1[0] <= s1 + slack or rhs[start] > g[start]):
            break
        old1, old2 = k1[0], k2[0]
        mu = min(g[top], rhs[top])
        new1 = mu + octile(start, top, width, scale) + km
        if old1 < new1 or (old1 == new1 and old2 < mu):
            heap_set(nodes, k1, k2, pos, size, top, new1, mu)
            continue
        expanded += 1
        r, c = top // width, top % width
        if g[top] > rhs[top]:
            g[top] = rhs[top]
            heap_remove(nodes, k1, k2, pos, size, top)
            gu = g[top]
            for d in range(8):  # predecessors s = top - step(d), edge cost[d, s]
                rr, cc = r - DR[d], c - DC[d]
                if rr < 0 or rr >= height or cc < 0 or cc >= width:
                    continue
                s = rr * width + cc
                v = cost[d, rr, cc] + gu
                if s != goal and v < rhs[s]:  # unchanged rhs: its queue entry stays valid
                    rhs[s] = v
                    _update_vertex(g, rhs, nodes, k1, k2, pos, size, s, start, km, scale, width)
        else:
            g_old = g[top]
            g[top] = np.inf
            for d in range(8):
                rr, cc = r - DR[d], c - DC[d]
                if rr < 0 or rr >= height or cc < 0 or cc >= width:
                    continue
                s = rr * width + cc
                if s != goal and rhs[s] >= cost[d, rr, cc] + g_old:
                    rhs[s] = _best_successor(cost, g, s, height, width)[0]
                _update_vertex(g, rhs, nodes, k1, k2, pos, size, s, start, km, scale, width)
            if top != goal:
                rhs[top] = _best_successor(cost, g, top, height, width)[0]
            _update_vertex(g, rhs, nodes, k1, k2, pos, size, top, start, km, scale, width)
    return expanded


@njit(cache=True)
def dstar_changed(
    cost: Array,
    g: Array,
    rhs: Array,
    nodes: Array,
    k1: Array,
    k2: Array,
    pos: Array,
    size: Array,
    cells: Array,
    start: int,
    goal: int,
    km: float,
    scale: float,
) -> None:
    """Out-edges of ``cells`` (M, 2) changed: recompute their rhs and requeue them."""
    height, width = cost.shape[1], cost.shape[2]
    for i in range(cells.shape[0]):
        u = cells[i, 0] * width + cells[i, 1]
        if u != goal:
            rhs[u] = _best_successor(cost, g, u, height, width)[0]
        _update_vertex(g, rhs, nodes, k1, k2, pos, size, u, start, km, scale, width)


@njit(cache=True)
def dstar_path(cost: Array, g: Array, start: int, goal: int) -> Array:
    """Greedy descent of c + g from ``start``; empty when no finite step exists."""
    height, width = cost.shape[1], cost.shape[2]
    n = height * width
    out = np.empty(n, dtype=np.int64)
    out[0] = start
    count = 1
    u = start
    while u != goal:
        best, d = _best_successor(cost, g, u, height, width)
        if d < 0 or best == np.inf or count >= n:
            return np.empty(0, dtype=np.int64)
        u += DR[d] * width + DC[d]
        out[count] = u
        count += 1
    return out[:count].copy()
