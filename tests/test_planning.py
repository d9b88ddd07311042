"""A* and the edge-cost builders against independent oracles: scikit-image and Moving AI."""

from __future__ import annotations

import pickle
from pathlib import Path

import numpy as np
import pytest
from skimage.graph import MCP_Geometric

from cams.config.mission import MarsParams, PlannerSpec, Zone
from cams.config.robot_model import load_robot_model
from cams.planning import (
    BUCKET_SLACK,
    DIRECTIONS,
    STEP_LENGTHS,
    NoPath,
    astar,
    edge_costs_from_nodes,
    edge_costs_from_terrain,
    forbid,
    plan_on_site,
    site_edge_costs,
)
from cams.planning import kernels as search_kernels
from cams.world.site import make_site_maps
from cams.world.terrain import Terrain, fractal_relief, generate_mars

REPO = Path(__file__).resolve().parents[1]
MOVINGAI = Path(__file__).resolve().parent / "data" / "movingai"  # MIT, see its LICENSE-hog2.txt
ROBOT = load_robot_model(REPO / "robots" / "atrv-mini.toml")


def mcp_cost(node_cost: np.ndarray, start, goal) -> float:
    costs, _ = MCP_Geometric(node_cost, fully_connected=True).find_costs([start], [goal])
    return float(costs[goal])


def assert_valid_path(edge_cost, path, start, goal):
    cells = path.cells
    assert cells.dtype.kind == "i" and cells.shape[1] == 2
    assert tuple(cells[0]) == tuple(start) and tuple(cells[-1]) == tuple(goal)
    steps = np.diff(cells, axis=0)
    assert np.all(np.abs(steps).max(axis=1) == 1), "consecutive cells must be 8-neighbours"
    lookup = {tuple(d): i for i, d in enumerate(DIRECTIONS)}
    dirs = [lookup[tuple(s)] for s in steps]
    edges = edge_cost[dirs, cells[:-1, 0], cells[:-1, 1]]
    assert np.all(np.isfinite(edges))
    assert np.isclose(edges.sum(), path.cost, rtol=1e-12, atol=0)


def test_directions_are_the_8_moves_with_reverse_at_7_minus_d():
    assert DIRECTIONS.shape == (8, 2)
    assert {tuple(d) for d in DIRECTIONS} == {(a, b) for a in (-1, 0, 1) for b in (-1, 0, 1)} - {
        (0, 0)
    }
    assert np.array_equal(DIRECTIONS[::-1], -DIRECTIONS)
    assert np.allclose(STEP_LENGTHS, np.hypot(*DIRECTIONS.T))


def test_mcp_geometric_convention_matches_a_hand_computation():
    # Row path 1 -> 2 -> 4: (1+2)/2 + (2+4)/2 = 4.5; a diagonal 1 -> 3 costs sqrt(2) * 2.
    row = np.array([[1.0, 2.0, 4.0]])
    assert mcp_cost(row, (0, 0), (0, 2)) == pytest.approx(4.5, rel=1e-15)
    assert astar(edge_costs_from_nodes(row), (0, 0), (0, 2)).cost == pytest.approx(4.5, rel=1e-15)
    square = np.array([[1.0, 9.0], [9.0, 3.0]])
    hand = np.sqrt(2.0) * (1.0 + 3.0) / 2
    assert mcp_cost(square, (0, 0), (1, 1)) == pytest.approx(hand, rel=1e-15)
    assert astar(edge_costs_from_nodes(square), (0, 0), (1, 1)).cost == pytest.approx(
        hand, rel=1e-15
    )


@pytest.mark.parametrize("seed", range(6))
def test_astar_cost_equals_scikit_image_on_random_smooth_grids(seed):
    rng = np.random.default_rng(seed)
    shape = (int(rng.integers(20, 70)), int(rng.integers(20, 70)))
    node = 1.0 + rng.uniform(1, 20) * fractal_relief(shape, rng.uniform(0.3, 0.9), seed)
    edges = edge_costs_from_nodes(node)
    for _ in range(5):
        start = (int(rng.integers(shape[0])), int(rng.integers(shape[1])))
        goal = (int(rng.integers(shape[0])), int(rng.integers(shape[1])))
        path = astar(edges, start, goal)
        assert path.cost == pytest.approx(mcp_cost(node, start, goal), rel=1e-9, abs=0)
        assert_valid_path(edges, path, start, goal)
        assert 1 <= path.expanded <= node.size


@pytest.mark.parametrize("case", ["free steps", "steep steps"])
def test_the_binary_heap_takes_over_where_buckets_cannot(case):
    # Zero-cost steps leave no bucket width; steps 10^5 x the cheapest overflow the ring.
    rng = np.random.default_rng(8)
    node = 1.0 + 4.0 * fractal_relief((40, 50), 0.6, 8)
    if case == "free steps":
        node[10:25, 5:30] = 0.0
    else:
        node[rng.random(node.shape) < 0.05] = 1e5
    edges = edge_costs_from_nodes(node)
    scale = float((edges.reshape(8, -1).min(axis=1) / STEP_LENGTHS).min())
    if case == "free steps":
        assert scale == 0.0
    else:
        _, total, _ = search_kernels.astar_buckets(
            edges, 0, 39 * 50 + 49, scale * (1 - BUCKET_SLACK), scale * BUCKET_SLACK
        )
        assert total == search_kernels.OVERFLOW
    for goal in [(39, 49), (0, 49), (20, 0)]:
        path = astar(edges, (0, 0), goal)
        assert path.cost == pytest.approx(mcp_cost(node, (0, 0), goal), rel=1e-9, abs=1e-12)
        assert_valid_path(edges, path, (0, 0), goal)


def test_start_equal_to_goal_is_a_one_cell_path():
    path = astar(edge_costs_from_nodes(np.ones((3, 4))), (1, 2), (1, 2))
    assert path.cells.tolist() == [[1, 2]] and path.cost == 0.0


def test_corner_cutting_rule():
    node = np.array([[1.0, np.inf], [1.0, 1.0]])
    cut = edge_costs_from_nodes(node, corner_cutting=True)
    strict = edge_costs_from_nodes(node, corner_cutting=False)
    se = int(np.flatnonzero((DIRECTIONS == (1, 1)).all(axis=1))[0])
    assert cut[se, 0, 0] == pytest.approx(np.sqrt(2.0))
    assert strict[se, 0, 0] == np.inf
    assert astar(strict, (0, 0), (1, 1)).cost == pytest.approx(2.0)
    assert np.all(np.isinf(cut[:, 0, 1])) and np.all(np.isinf(strict[:, 0, 1]))


def _movingai(name: str):
    lines = (MOVINGAI / name).read_text().splitlines()
    height = int(lines[1].split()[1])
    grid = np.array([list(row) for row in lines[4 : 4 + height]])
    node = np.where(np.isin(grid, [".", "G", "S"]), 1.0, np.inf)
    scenarios = []
    for line in (MOVINGAI / f"{name}.scen").read_text().splitlines()[1:]:
        f = line.split("\t")
        if len(f) == 9:
            sx, sy, gx, gy = (int(v) for v in f[4:8])
            scenarios.append(((sy, sx), (gy, gx), float(f[8])))
    return node, scenarios


@pytest.mark.parametrize("name", ["arena.map", "Berlin_0_256.map"])
def test_every_movingai_scenario_matches_its_optimum(name):
    node, scenarios = _movingai(name)
    edges = edge_costs_from_nodes(node, corner_cutting=False)
    assert len(scenarios) > 100
    for start, goal, optimum in scenarios:
        path = astar(edges, start, goal)
        assert abs(path.cost - optimum) <= 1e-4, (name, start, goal, path.cost, optimum)


def test_unreachable_goal_and_forbidden_ends_raise_nopath_naming_both():
    node = np.ones((5, 5))
    node[:, 2] = np.inf
    edges = edge_costs_from_nodes(node)
    with pytest.raises(NoPath, match=r"from \(0, 0\) to \(4, 4\): the goal is unreachable"):
        astar(edges, (0, 0), (4, 4))
    with pytest.raises(NoPath, match=r"from \(1, 2\) to \(4, 4\): the start lies in forbidden"):
        astar(edges, (1, 2), (4, 4))
    with pytest.raises(NoPath, match=r"from \(0, 0\) to \(3, 2\): the goal lies in forbidden"):
        astar(edges, (0, 0), (3, 2))
    assert issubclass(NoPath, ValueError)


def test_bad_input_is_a_clear_error():
    edges = edge_costs_from_nodes(np.ones((4, 4)))
    with pytest.raises(ValueError, match=r"start: cell \(4, 0\) lies off the 4 x 4 grid"):
        astar(edges, (4, 0), (0, 0))
    with pytest.raises(ValueError, match=r"expected shape \(8, H, W\)"):
        astar(edges[:4], (0, 0), (1, 1))
    bad = edges.copy()
    bad[3, 2, 2] = np.nan
    with pytest.raises(ValueError, match="1 NaN"):
        astar(bad, (0, 0), (1, 1))
    with pytest.raises(ValueError, match=r"found -1.0 at row 0, col 1 \(3 bad value"):
        edge_costs_from_nodes(np.where(np.eye(4, k=1) > 0, -1.0, 1.0))


def test_finite_off_grid_edges_are_not_followed_and_the_input_is_untouched():
    edges = np.ones((8, 3, 3))
    path = astar(edges, (0, 0), (0, 2))
    assert path.cost == 2.0 and (path.cells >= 0).all() and (path.cells < 3).all()
    assert np.all(edges == 1.0)


def test_forbid_matches_rebuilding_from_blocked_nodes():
    rng = np.random.default_rng(3)
    node = 1.0 + rng.random((12, 15))
    mask = np.zeros(node.shape, bool)
    mask[4:7, 5:9] = True
    mask[0, 0] = True
    for corner_cutting in (True, False):
        edges = edge_costs_from_nodes(node, corner_cutting)
        changed = forbid(edges, mask, corner_cutting)
        expected = edge_costs_from_nodes(np.where(mask, np.inf, node), corner_cutting)
        assert np.array_equal(edges, expected)
        differs = {
            tuple(c)
            for c in np.argwhere(
                np.any(edge_costs_from_nodes(node, corner_cutting) != expected, axis=0)
            )
        }
        assert differs <= {tuple(c) for c in changed}


def test_terrain_cost_is_alpha2_distance_on_flat_ground_and_uphill_costs_more():
    flat = Terrain(np.zeros((6, 6)), 0.5)
    weights = PlannerSpec(alpha1=0.0, alpha2=2.0, tau=0.0)
    edges = edge_costs_from_terrain(flat, ROBOT, weights)
    inner = edges[:, 2, 2]
    assert np.allclose(inner, 2.0 * 0.5 * STEP_LENGTHS)
    assert np.isinf(edges[0, 0, 0])  # NW from the corner leaves the grid
    x = np.arange(8) * 0.5
    tilted = Terrain(np.tile(0.2 * x, (8, 1)), 0.5)  # rises towards +x (east = +col)
    edges = edge_costs_from_terrain(tilted, ROBOT, PlannerSpec(alpha1=1.0, alpha2=1.0, tau=0.0))
    east = int(np.flatnonzero((DIRECTIONS == (0, 1)).all(axis=1))[0])
    west = 7 - east
    # Uphill: m g (C_rr run + rise) / eta + D (the plane's roughness is 0); downhill: D only.
    p = ROBOT.power
    uphill = ROBOT.geometry.mass * 9.81 * (p.rolling_resistance * 0.5 + 0.1) / p.efficiency
    assert edges[east, 3, 3] == pytest.approx(uphill + np.hypot(0.5, 0.1), rel=1e-9)
    assert edges[west, 3, 4] == pytest.approx(np.hypot(0.5, 0.1), rel=1e-12)
    # A pluggable energy model: one joule per metre of climb, nothing downhill.
    climb = edge_costs_from_terrain(
        tilted,
        ROBOT,
        PlannerSpec(alpha1=1.0, alpha2=0.0, tau=0.0),
        energy=lambda phi, k, length: np.maximum(k, 0) * length / np.sqrt(1 + k * k),
    )
    assert climb[east, 3, 3] == pytest.approx(0.1) and climb[west, 3, 4] == 0.0


def test_terrain_forbidden_cells_are_closed_both_ways():
    terrain = Terrain(np.zeros((6, 6)), 1.0)
    forbidden = np.zeros((6, 6), bool)
    forbidden[2, 3] = True
    edges = edge_costs_from_terrain(terrain, ROBOT, PlannerSpec(tau=0.0), forbidden=forbidden)
    assert np.all(np.isinf(edges[:, 2, 3]))
    for d, (dr, dc) in enumerate(DIRECTIONS):
        assert np.isinf(edges[d, 2 - dr, 3 - dc])


def test_plan_on_site_stays_in_free_space_and_names_points_in_metres():
    terrain = generate_mars((64, 64), 0.5, MarsParams(relief=0.6, craters=2, boulders=8), seed=7)
    weights = PlannerSpec(alpha1=0.01, epsilon=0.5, tau=0.3, delta=1.5)
    mines = Zone(id="mines", shape="circle", center=(16.0, 16.0), radius=3.0)
    site = make_site_maps(terrain, ROBOT, weights, [mines], include_hidden=False)
    path = plan_on_site(site, ROBOT, weights, (3.0, 3.0), (26.0, 26.0))
    assert not site.forbidden[path.cells[:, 0], path.cells[:, 1]].any()
    edges = edge_costs_from_terrain(
        site.terrain, ROBOT, weights, roughness=site.roughness, forbidden=site.forbidden
    )
    shared = site_edge_costs(site, ROBOT, weights)
    assert np.array_equal(shared, edges) and site_edge_costs(site, ROBOT, weights) is shared
    with pytest.raises(ValueError, match="read-only"):
        forbid(shared, site.forbidden)
    assert_valid_path(
        edges, path, site.terrain.world_to_cell(3.0, 3.0), site.terrain.world_to_cell(26.0, 26.0)
    )
    with pytest.raises(NoPath, match=r"from \(3, 3\) m, cell \(6, 6\) to \(16, 16\) m"):
        plan_on_site(site, ROBOT, weights, (3.0, 3.0), (16.0, 16.0))  # inside the minefield


def test_nopath_survives_pickling():
    err = pickle.loads(pickle.dumps(NoPath((0, 1), (2, 3), "the goal is unreachable")))
    assert isinstance(err, NoPath) and err.goal == (2, 3)
    assert str(err) == "no path from (0, 1) to (2, 3): the goal is unreachable"
