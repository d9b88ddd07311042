"""D* Lite against a fresh A* after long random sequences of map changes and moves."""

from __future__ import annotations

import numpy as np
import pytest

from cams.planning import DStarLite, NoPath, astar, changed_cells, edge_costs_from_nodes, forbid
from cams.world.terrain import fractal_relief


def _change(rng: np.random.Generator, node: np.ndarray, base: np.ndarray) -> np.ndarray:
    """One random edit of the node costs: add or remove a block, raise or lower a patch."""
    rows, cols = node.shape
    h, w = int(rng.integers(1, 7)), int(rng.integers(1, 7))
    r, c = int(rng.integers(0, rows - h + 1)), int(rng.integers(0, cols - w + 1))
    patch = (slice(r, r + h), slice(c, c + w))
    new = node.copy()
    kind = rng.integers(5)
    if kind == 0:
        new[patch] = np.inf  # a block appears
    elif kind == 1:
        new[patch] = base[patch]  # a block (or any edit) is undone
    elif kind == 2:
        new[patch] *= rng.uniform(1.2, 4.0)  # costs raised
    elif kind == 3:
        new[patch] = np.maximum(new[patch] * rng.uniform(0.3, 0.9), 1.0)  # lowered, not below 1
    else:
        new[patch] = rng.uniform(0.5, 1.0)  # lowered below the old minimum: heuristic shrinks
    return new


@pytest.mark.parametrize("seed", range(8))
def test_replans_equal_fresh_astar_through_changes_and_moves(seed):
    rng = np.random.default_rng(seed)
    shape = (int(rng.integers(15, 40)), int(rng.integers(15, 40)))
    corner_cutting = bool(seed % 2)
    base = 1.0 + 5.0 * fractal_relief(shape, 0.7, seed)
    node = base.copy()
    start, goal = (0, 0), (shape[0] - 1, shape[1] - 1)
    edges = edge_costs_from_nodes(node, corner_cutting)
    planner = DStarLite(edges, start, goal)
    path = planner.plan()
    assert path.cost == pytest.approx(astar(edges, start, goal).cost, rel=1e-9)
    checked = incremental = 0
    for _ in range(60):
        node = _change(rng, node, base)
        for end in (planner.start, goal):  # keep the ends free, so most maps stay solvable
            node[end] = min(node[end], base[end])
        new = edge_costs_from_nodes(node, corner_cutting)
        planner.update(new, changed_cells(edges, new))
        edges = new
        try:
            fresh = astar(edges, planner.start, goal)
        except NoPath:
            with pytest.raises(NoPath):
                planner.plan()
            continue
        path = planner.plan()
        assert path.cost == pytest.approx(fresh.cost, rel=1e-9), (seed, checked)
        assert tuple(path.cells[0]) == planner.start and tuple(path.cells[-1]) == goal
        checked += 1
        incremental += path.expanded < fresh.expanded  # reused the previous search
        if len(path.cells) > 2 and rng.random() < 0.6:  # the robot advances along its plan
            step = int(rng.integers(1, min(4, len(path.cells) - 1) + 1))
            planner.move_start(path.cells[step])
    assert checked > 20 and incremental > 0


def test_block_across_the_path_then_removed():
    node = np.ones((30, 30))
    edges = edge_costs_from_nodes(node)
    planner = DStarLite(edges, (15, 0), (15, 29))
    assert planner.plan().cost == pytest.approx(29.0)
    wall = np.zeros(node.shape, bool)
    wall[5:25, 10] = True
    blocked = edges.copy()
    planner.update(blocked, forbid(blocked, wall))
    replanned = planner.plan()
    assert replanned.cost == pytest.approx(astar(blocked, (15, 0), (15, 29)).cost, rel=1e-12)
    assert replanned.cost > 29.0
    assert not wall[replanned.cells[:, 0], replanned.cells[:, 1]].any()
    planner.update(edges, changed_cells(blocked, edges))
    assert planner.plan().cost == pytest.approx(29.0)


def test_unreachable_goal_raises_nopath_and_recovers():
    node = np.ones((12, 12))
    edges = edge_costs_from_nodes(node)
    planner = DStarLite(edges, (0, 0), (11, 11))
    planner.plan()
    ring = np.zeros(node.shape, bool)
    ring[8:, 8] = ring[8, 8:] = True
    walled = edges.copy()
    planner.update(walled, forbid(walled, ring))
    with pytest.raises(NoPath, match=r"from \(0, 0\) to \(11, 11\): the goal is unreachable"):
        planner.plan()
    planner.update(edges, changed_cells(walled, edges))
    assert planner.plan().cost == pytest.approx(astar(edges, (0, 0), (11, 11)).cost)
    inside = edges.copy()
    planner.update(inside, forbid(inside, np.eye(12, dtype=bool) & (np.arange(12) == 11)))
    with pytest.raises(NoPath, match="the goal lies in forbidden space"):
        planner.plan()


def test_bad_updates_are_clear_errors():
    edges = edge_costs_from_nodes(np.ones((5, 5)))
    planner = DStarLite(edges, (0, 0), (4, 4))
    with pytest.raises(ValueError, match=r"expected shape \(8, 5, 5\)"):
        planner.update(edge_costs_from_nodes(np.ones((4, 5))), np.empty((0, 2), int))
    with pytest.raises(ValueError, match=r"cell \(7, 1\) lies off the 5 x 5 grid"):
        planner.update(edges, np.array([[7, 1]]))
    with pytest.raises(ValueError, match=r"cell: cell \(-1, 0\) lies off"):
        planner.move_start((-1, 0))


@pytest.mark.parametrize("seed", range(6))
def test_replans_on_even_ground_with_tied_keys_equal_fresh_astar(seed):
    """On flat ground many keys tie with the start's and float sums break the ties
    either way; rocks appearing one by one ahead of the robot must not end the search early."""
    rng = np.random.default_rng(100 + seed)
    shape = (32, 64)
    scale = 0.5  # cost per cell of a 0.5 m grid
    edges = edge_costs_from_nodes(np.full(shape, scale))
    start, goal = (14, 18), (14, 58)
    planner = DStarLite(edges, start, goal)
    planner.plan()
    checked = 0
    for _ in range(25):
        rock = np.zeros(shape, bool)
        r, c = int(rng.integers(4, 28)), int(rng.integers(30, 40))
        rock[r - 1 : r + 2, c - 1 : c + 2] = True
        rock[planner.start] = rock[goal] = False
        edges = edges.copy()
        planner.update(edges, forbid(edges, rock))
        try:
            fresh = astar(edges, planner.start, goal)
        except NoPath:
            continue
        assert planner.plan().cost == pytest.approx(fresh.cost, rel=1e-9)
        checked += 1
    assert checked > 10
