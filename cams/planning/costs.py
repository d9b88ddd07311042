"""Edge-cost arrays (DESIGN §3): the cost of leaving each cell in each of the 8 directions.

``cost[d, r, c]`` is the cost of leaving cell (r, c) in direction ``DIRECTIONS[d]``,
``inf`` where the move is not allowed (off the grid included). Builders make one
from a node-cost array or from terrain, robot model and weights.
"""

from __future__ import annotations

import numpy as np

from cams.config.mission import PlannerSpec
from cams.config.robot_model import RobotModel
from cams.planning import kernels
from cams.planning.memo import Recent
from cams.world import site as site_mod
from cams.world.energy import EnergyModel, RollingEnergy
from cams.world.site import SiteMaps
from cams.world.terrain import Terrain

DIRECTIONS = np.stack([kernels.DR, kernels.DC], axis=1)
"""(8, 2) int (drow, dcol): (-1, -1), (-1, 0), (-1, 1), (0, -1), (0, 1), (1, -1), (1, 0), (1, 1).

Rows run along +y and columns along +x, so in world terms these are SW, S, SE,
W, E, NW, N, NE; direction ``7 - d`` is the reverse of ``d``.
"""
DIRECTIONS.flags.writeable = False
STEP_LENGTHS = np.hypot(DIRECTIONS[:, 0], DIRECTIONS[:, 1])
"""Length of each move in cells: 1 or √2."""
STEP_LENGTHS.flags.writeable = False


def _pairs(dr: int, dc: int, rows: int, cols: int) -> tuple[tuple[slice, slice], ...]:
    """Slices of the cells that have a neighbour in direction (dr, dc), and of those neighbours."""

    def axis(d: int, n: int) -> tuple[slice, slice]:
        return slice(max(0, -d), n - max(0, d)), slice(max(0, d), n + min(0, d))

    (rs, rd), (cs, cd) = axis(dr, rows), axis(dc, cols)
    return (rs, cs), (rd, cd)


def _apply_blocked(cost: np.ndarray, blocked: np.ndarray, corner_cutting: bool) -> None:
    """Set to inf every edge from or to a blocked cell.

    Without corner cutting also every diagonal past a blocked orthogonal neighbour.
    """
    rows, cols = blocked.shape
    for d, (dr, dc) in enumerate(DIRECTIONS):
        src, dst = _pairs(int(dr), int(dc), rows, cols)
        bad = blocked[src] | blocked[dst]
        if not corner_cutting and dr and dc:
            bad |= blocked[dst[0], src[1]] | blocked[src[0], dst[1]]
        cost[d][src][bad] = np.inf


def edge_costs_from_nodes(node_cost: np.ndarray, corner_cutting: bool = True) -> np.ndarray:
    """Edge costs step length × (c_a + c_b) / 2 of a node-cost grid; ``inf`` nodes are blocked.

    Step lengths are in cells (1, √2), the cost convention of scikit-image
    ``MCP_Geometric``. With ``corner_cutting=False`` a diagonal move is forbidden
    when either orthogonal neighbour is blocked (the Moving AI rule).
    """
    c = np.asarray(node_cost, dtype=np.float64)
    if c.ndim != 2:
        raise ValueError(f"node_cost: expected a 2-D grid, found shape {c.shape}")
    bad = np.isnan(c) | (c < 0)
    if bad.any():
        r, col = np.argwhere(bad)[0]
        raise ValueError(
            f"node_cost: expected costs >= 0 or inf, found {float(c[r, col])} "
            f"at row {int(r)}, col {int(col)} ({int(bad.sum())} bad value(s))"
        )
    rows, cols = c.shape
    out = np.full((8, rows, cols), np.inf)
    for d, (dr, dc) in enumerate(DIRECTIONS):
        src, dst = _pairs(int(dr), int(dc), rows, cols)
        out[d][src] = STEP_LENGTHS[d] * 0.5 * (c[src] + c[dst])
    if not corner_cutting:
        _apply_blocked(out, np.isinf(c), corner_cutting=False)
    return out


def edge_costs_from_terrain(
    terrain: Terrain,
    robot: RobotModel,
    weights: PlannerSpec,
    *,
    roughness: np.ndarray | None = None,
    forbidden: np.ndarray | None = None,
    energy: EnergyModel | None = None,
) -> np.ndarray:
    """Cost (4) of every step: α₁·P(φ, k) + α₂·D, ``inf`` into or out of forbidden cells.

    D is the 3-D step length in metres, k the signed slope (uphill > 0), φ the
    mean roughness of the two cells. ``roughness`` and ``forbidden`` default to
    what the terrain and robot give (challenging terrain grown by τ); pass the
    :class:`~cams.world.terrain.SiteMaps` grids to add prohibited space and obstacles.
    ``energy`` defaults to :class:`~cams.world.energy.RollingEnergy` of the robot.
    ``weights.corner_cutting=False`` forbids diagonals past a forbidden cell.
    """
    z = terrain.elevation
    res = terrain.resolution
    if roughness is None:
        roughness = site_mod.roughness(terrain, robot.geometry.footprint_radius, weights.roughness)
    if forbidden is None:
        hard = site_mod.challenging(roughness, site_mod.slope(terrain), robot)
        forbidden = site_mod.within(hard, weights.tau, res)
    for name, grid in (("roughness", roughness), ("forbidden", forbidden)):
        if np.shape(grid) != terrain.shape:
            raise ValueError(f"{name}: expected shape {terrain.shape}, found {np.shape(grid)}")
    model = energy if energy is not None else RollingEnergy.of(robot)
    rows, cols = terrain.shape
    out = np.full((8, rows, cols), np.inf)
    for d in (4, 5, 6, 7):  # E, NW, N, NE (world); reverses 7 - d share length and roughness
        dr, dc = (int(v) for v in DIRECTIONS[d])
        src, dst = _pairs(dr, dc, rows, cols)
        run = STEP_LENGTHS[d] * res
        rise = z[dst] - z[src]
        length = np.hypot(rise, run)
        phi = roughness[src] + roughness[dst]
        phi *= 0.5
        k = np.divide(rise, run, out=rise)
        for direction, cells, slope_ in ((d, src, k), (7 - d, dst, -k)):
            step = np.multiply(length, weights.alpha2, out=out[direction][cells])
            if weights.alpha1:
                step += weights.alpha1 * model(phi, slope_, length)
    _apply_blocked(out, np.asarray(forbidden, dtype=bool), weights.corner_cutting)
    return out


def forbid(edge_cost: np.ndarray, mask: np.ndarray, corner_cutting: bool = True) -> np.ndarray:
    """Block the cells of ``mask`` in place (e.g. an obstacle just seen); return changed cells.

    The result is the (M, 2) array of cells whose out-edges may have changed, as
    :meth:`DStarLite.update` wants it. Only the mask's bounding box is touched.
    """
    mask = np.asarray(mask, dtype=bool)
    if mask.shape != edge_cost.shape[1:]:
        raise ValueError(f"mask: expected shape {edge_cost.shape[1:]}, found {mask.shape}")
    hits = np.argwhere(mask)
    if not len(hits):
        return np.empty((0, 2), dtype=np.int64)
    (r0, c0), (r1, c1) = hits.min(axis=0) - 1, hits.max(axis=0) + 2
    r0, c0 = max(r0, 0), max(c0, 0)
    window = (slice(r0, r1), slice(c0, c1))
    _apply_blocked(edge_cost[(slice(None), *window)], mask[window], corner_cutting)
    near = np.argwhere(site_mod.within(mask[window], 1.5, 1.0))
    changed: np.ndarray = near + np.array([r0, c0])
    return changed


def changed_cells(old: np.ndarray, new: np.ndarray) -> np.ndarray:
    """(M, 2) cells whose out-edges differ between two edge-cost arrays."""
    if old.shape != new.shape:
        raise ValueError(f"edge costs: shapes differ, {old.shape} and {new.shape}")
    return np.argwhere(np.any(old != new, axis=0))


# ---------------------------------------------------------------- search
#: Edge costs kept: a robot's own map, its estimates of teammates of each model, and (in
#: a host) its neighbours'; a build of a 512² site takes about 150 ms.
_edge_costs: Recent[np.ndarray] = Recent(8)


def site_edge_costs(site: SiteMaps, model: RobotModel, weights: PlannerSpec) -> np.ndarray:
    """The edge costs of a site for one robot model and weights, built once and shared.

    The array is read-only (copy it before :func:`forbid`). Kept by the site's
    content, so the robots of a host with equal maps build it once.
    """

    def build() -> np.ndarray:
        cost = edge_costs_from_terrain(
            site.terrain, model, weights, roughness=site.roughness, forbidden=site.forbidden
        )
        cost.flags.writeable = False
        return cost

    return _edge_costs.get((site.fingerprint, model, weights), build)
