"""The indexed binary min-heap of the planners' compiled loops (numba, ``cache=True``).

Keys are pairs of floats ordered lexicographically, held in ``k1``/``k2`` beside
the heap array ``nodes``; ``pos[cell]`` is the cell's slot (-1 when not queued),
so a cell is in the heap at most once and its key can be raised, lowered or
removed in O(log n). ``size`` is a one-element array so the compiled callers
can share it.
"""

from __future__ import annotations

from typing import Any

import numpy.typing as npt
from numba import njit

Array = npt.NDArray[Any]  # numba infers the element types; mypy checks the calls


@njit(cache=True, inline="always")
def _before(a1: float, a2: float, b1: float, b2: float) -> bool:
    """Key (a1, a2) orders before key (b1, b2)."""
    return a1 < b1 or (a1 == b1 and a2 < b2)


@njit(cache=True, inline="always")
def _place(
    nodes: Array, k1: Array, k2: Array, pos: Array, i: int, node: int, a: float, b: float
) -> None:
    """Put ``node`` with key (a, b) in slot i."""
    nodes[i], pos[node], k1[i], k2[i] = node, i, a, b


@njit(cache=True)
def sift_up(
    nodes: Array, k1: Array, k2: Array, pos: Array, i: int, node: int, a: float, b: float
) -> None:
    """Move the hole at slot i up until (a, b) fits, then put ``node`` there."""
    while i > 0:
        parent = (i - 1) >> 1
        if not _before(a, b, k1[parent], k2[parent]):
            break
        _place(nodes, k1, k2, pos, i, nodes[parent], k1[parent], k2[parent])
        i = parent
    _place(nodes, k1, k2, pos, i, node, a, b)


@njit(cache=True)
def sift_down(
    nodes: Array, k1: Array, k2: Array, pos: Array, size: int, i: int, node: int, a: float, b: float
) -> None:
    """Move the hole at slot i down until (a, b) fits, then put ``node`` there."""
    while True:
        child = 2 * i + 1
        if child >= size:
            break
        if child + 1 < size and _before(k1[child + 1], k2[child + 1], k1[child], k2[child]):
            child += 1
        if not _before(k1[child], k2[child], a, b):
            break
        _place(nodes, k1, k2, pos, i, nodes[child], k1[child], k2[child])
        i = child
    _place(nodes, k1, k2, pos, i, node, a, b)


@njit(cache=True)
def heap_set(
    nodes: Array, k1: Array, k2: Array, pos: Array, size: Array, node: int, a: float, b: float
) -> None:
    """Insert ``node`` with key (a, b), or move it there if already queued."""
    i = pos[node]
    if i < 0:
        i = size[0]
        size[0] += 1
        sift_up(nodes, k1, k2, pos, i, node, a, b)
    elif _before(a, b, k1[i], k2[i]):
        sift_up(nodes, k1, k2, pos, i, node, a, b)
    else:
        sift_down(nodes, k1, k2, pos, size[0], i, node, a, b)


@njit(cache=True)
def heap_remove(nodes: Array, k1: Array, k2: Array, pos: Array, size: Array, node: int) -> None:
    """Take ``node`` out of the heap (no-op if it is not queued)."""
    i = pos[node]
    if i < 0:
        return
    pos[node] = -1
    last = size[0] - 1
    size[0] = last
    if i == last:
        return
    m, a, b = nodes[last], k1[last], k2[last]
    if i > 0 and _before(a, b, k1[(i - 1) >> 1], k2[(i - 1) >> 1]):
        sift_up(nodes, k1, k2, pos, i, m, a, b)
    else:
        sift_down(nodes, k1, k2, pos, last, i, m, a, b)
