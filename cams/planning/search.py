"""A* and D* Lite on edge-cost arrays (DESIGN §3), with one admissible heuristic.

The heuristic is ``m`` × octile distance in cells, ``m`` the smallest cost per
cell of step length anywhere in the array (see :mod:`cams.planning`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from cams.config.mission import PlannerSpec
from cams.config.robot_model import RobotModel
from cams.planning import kernels
from cams.planning.costs import DIRECTIONS, STEP_LENGTHS, site_edge_costs
from cams.world.site import SiteMaps

Cell = Sequence[int] | np.ndarray
"""A grid cell (row, col): a pair of ints or an array of two."""

BUCKET_SLACK = 1.0 / 16
"""A* buckets: heuristic m(1 - slack) × octile, so every reduced step costs >= m·slack."""
_DIRECTION_OF = np.full(9, -1, dtype=np.int64)  # (drow + 1) * 3 + dcol + 1 -> direction
_DIRECTION_OF[(DIRECTIONS[:, 0] + 1) * 3 + DIRECTIONS[:, 1] + 1] = np.arange(8)


class NoPath(ValueError):
    """The goal cannot be reached from the start; the message names both and why."""

    def __init__(self, start: object, goal: object, reason: str):
        self.start, self.goal, self.reason = start, goal, reason
        super().__init__(f"no path from {start} to {goal}: {reason}")

    def __reduce__(self) -> tuple[type[NoPath], tuple[object, object, str]]:
        return NoPath, (self.start, self.goal, self.reason)


@dataclass(frozen=True, eq=False)
class Path:
    """A plan: ``cells`` (N, 2) int (row, col) start to goal, its ``cost``, cells ``expanded``."""

    cells: np.ndarray
    cost: float
    expanded: int


# ---------------------------------------------------------------- edge costs


def _edge_costs(edge_cost: np.ndarray) -> np.ndarray:
    """The array as float64 C-contiguous, shape checked, moves off the grid ``inf``.

    No copy is made when the array already is all that (the builders' output is).
    """
    cost = np.ascontiguousarray(edge_cost, dtype=np.float64)
    if cost.ndim != 3 or cost.shape[0] != 8 or min(cost.shape[1:]) < 1:
        raise ValueError(f"edge_cost: expected shape (8, H, W), found {np.shape(edge_cost)}")
    leaks = []
    for d, (dr, dc) in enumerate(DIRECTIONS):
        if dr:
            leaks.append(cost[d, 0 if dr < 0 else -1, :])
        if dc:
            leaks.append(cost[d, :, 0 if dc < 0 else -1])
    if not all(np.isinf(edge).all() for edge in leaks):
        cost = cost.copy()
        for d, (dr, dc) in enumerate(DIRECTIONS):
            if dr:
                cost[d, 0 if dr < 0 else -1, :] = np.inf
            if dc:
                cost[d, :, 0 if dc < 0 else -1] = np.inf
    return cost


def _heuristic_scale(cost: np.ndarray, lowest: np.ndarray | None = None) -> float:
    """Smallest cost per cell of step length; rejects NaN and negative costs.

    ``lowest`` is each direction's minimum cost when the caller already has it.
    """
    if lowest is None:
        lowest = cost.reshape(8, -1).min(axis=1)  # NaN propagates into the minimum
    if np.isnan(lowest).any() or (lowest < 0).any():
        nans = int(np.isnan(cost).sum())
        negatives = int((cost < 0).sum())
        raise ValueError(
            f"edge_cost: expected costs >= 0 or inf, found {nans} NaN and "
            f"{negatives} negative value(s)"
        )
    best = float((lowest / STEP_LENGTHS).min())
    return best if np.isfinite(best) else 0.0


def _cell(cell: Cell, shape: tuple[int, ...], name: str) -> tuple[int, int]:
    """A (row, col) inside the grid, or a ValueError saying which end is wrong."""
    try:
        r, c = (int(v) for v in np.asarray(cell).reshape(2))
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected a cell (row, col), found {cell!r}") from None
    if not (0 <= r < shape[-2] and 0 <= c < shape[-1]):
        raise ValueError(f"{name}: cell ({r}, {c}) lies off the {shape[-2]} x {shape[-1]} grid")
    return r, c


def _check_ends(cost: np.ndarray, start: tuple[int, int], goal: tuple[int, int]) -> None:
    """NoPath when the start has no usable out-edge or the goal no usable in-edge."""
    if start == goal:
        return
    rows, cols = cost.shape[1:]
    if not np.isfinite(cost[:, start[0], start[1]]).any():
        raise NoPath(start, goal, "the start lies in forbidden space")
    ins = [
        cost[d, goal[0] - dr, goal[1] - dc]
        for d, (dr, dc) in enumerate(DIRECTIONS)
        if 0 <= goal[0] - dr < rows and 0 <= goal[1] - dc < cols
    ]
    if not np.isfinite(ins).any():
        raise NoPath(start, goal, "the goal lies in forbidden space")


def _path(cost: np.ndarray, flat: np.ndarray, expanded: int) -> Path:
    """Path of flat cell indices, its cost re-added edge by edge from the start."""
    cols = cost.shape[2]
    cells = np.stack([flat // cols, flat % cols], axis=1)
    steps = np.diff(cells, axis=0)
    dirs = _DIRECTION_OF[(steps[:, 0] + 1) * 3 + steps[:, 1] + 1]
    edges = cost[dirs, cells[:-1, 0], cells[:-1, 1]]
    total = float(np.cumsum(edges)[-1]) if len(edges) else 0.0  # in path order, like g
    return Path(cells=cells, cost=total, expanded=int(expanded))


def astar(edge_cost: np.ndarray, start: Cell, goal: Cell) -> Path:
    """Optimal path from ``start`` to ``goal`` (row, col) on an (8, H, W) edge-cost array.

    Raises :class:`NoPath` when the goal is unreachable or an end is forbidden.
    """
    cost = _edge_costs(edge_cost)
    s, g = _cell(start, cost.shape, "start"), _cell(goal, cost.shape, "goal")
    cells, lowest = kernels.by_cell(cost)  # the one pass over the costs finds their minima too
    scale = _heuristic_scale(cost, lowest)
    _check_ends(cost, s, g)
    cols = cost.shape[2]
    ends = s[0] * cols + s[1], g[0] * cols + g[1]
    total = kernels.OVERFLOW
    if scale > 0:  # every step costs > 0: the bucket queue, with h at (1 - slack) strength
        flat, total, expanded = kernels.astar_buckets(
            cost, *ends, scale * (1 - BUCKET_SLACK), scale * BUCKET_SLACK, cells
        )
    del cells
    if total == kernels.OVERFLOW:  # free steps, or steps too costly for the ring
        flat, _, expanded = kernels.astar(cost, *ends, scale)
    if not len(flat):
        raise NoPath(s, g, "the goal is unreachable")
    return _path(cost, flat, expanded)


class DStarLite:
    """Incremental replanning (optimized D* Lite with k_m, Koenig & Likhachev 2002).

    The search runs backward from the goal, so after :meth:`update` only the part
    of the map the change affects is searched again. The planner keeps a
    reference to the edge-cost array it was last given (no copy): change costs
    only by passing the new array and the changed cells to :meth:`update`.
    """

    def __init__(self, edge_cost: np.ndarray, start: Cell, goal: Cell):
        self._cost = _edge_costs(edge_cost)
        self._start = _cell(start, self._cost.shape, "start")
        self._goal = _cell(goal, self._cost.shape, "goal")
        self._scale = _heuristic_scale(self._cost)
        n = self._cost.shape[1] * self._cost.shape[2]
        self._g, self._rhs = np.empty(n), np.empty(n)
        self._nodes, self._pos = np.empty(n, np.int32), np.empty(n, np.int32)
        self._k1, self._k2 = np.empty(n), np.empty(n)
        self._size = np.zeros(1, np.int64)
        self._reset()

    @property
    def start(self) -> tuple[int, int]:
        """The robot's current cell."""
        return self._start

    @property
    def goal(self) -> tuple[int, int]:
        """The goal cell."""
        return self._goal

    def _flat(self, cell: tuple[int, int]) -> int:
        return int(cell[0] * self._cost.shape[2] + cell[1])

    def _reset(self) -> None:
        self._km = 0.0
        kernels.dstar_reset(
            self._g,
            self._rhs,
            self._nodes,
            self._k1,
            self._k2,
            self._pos,
            self._size,
            self._flat(self._start),
            self._flat(self._goal),
            self._scale,
            self._cost.shape[2],
        )

    def plan(self) -> Path:
        """Optimal path from the current start on the current costs (raises :class:`NoPath`)."""
        _check_ends(self._cost, self._start, self._goal)
        s, goal = self._flat(self._start), self._flat(self._goal)
        expanded = kernels.dstar_compute(
            self._cost,
            self._g,
            self._rhs,
            self._nodes,
            self._k1,
            self._k2,
            self._pos,
            self._size,
            s,
            goal,
            self._km,
            self._scale,
        )
        flat = (
            kernels.dstar_path(self._cost, self._g, s, goal)
            if self._rhs[s] < np.inf
            else np.empty(0, dtype=np.int64)
        )
        if not len(flat):
            raise NoPath(self._start, self._goal, "the goal is unreachable")
        return _path(self._cost, flat, expanded)

    def update(self, new_edge_cost: np.ndarray, changed_cells: np.ndarray) -> None:
        """Take the new costs; ``changed_cells`` (M, 2) are the cells whose out-edges changed.

        A cost lowered below the heuristic's per-step minimum would make the
        heuristic inadmissible, so such an update restarts the search instead.
        """
        cost = _edge_costs(new_edge_cost)
        if cost.shape != self._cost.shape:
            raise ValueError(
                f"new_edge_cost: expected shape {self._cost.shape}, found {cost.shape}"
            )
        cells = np.asarray(changed_cells).reshape(-1, 2)
        if not np.issubdtype(cells.dtype, np.integer) and len(cells):
            raise ValueError(f"changed_cells: expected integer (row, col), found {cells.dtype}")
        cells = cells.astype(np.int64)
        rows, cols = cost.shape[1:]
        off = (cells[:, 0] < 0) | (cells[:, 0] >= rows) | (cells[:, 1] < 0) | (cells[:, 1] >= cols)
        if off.any():
            r, c = cells[np.argmax(off)]
            raise ValueError(f"changed_cells: cell ({r}, {c}) lies off the {rows} x {cols} grid")
        edges = cost[:, cells[:, 0], cells[:, 1]]
        if np.isnan(edges).any() or (edges < 0).any():
            raise ValueError("new_edge_cost: expected costs >= 0 or inf at the changed cells")
        self._cost = cost
        lowest = (edges / STEP_LENGTHS[:, None]).min() if len(cells) else np.inf
        if lowest < self._scale:
            self._scale = float(lowest)
            self._reset()
            return
        kernels.dstar_changed(
            cost,
            self._g,
            self._rhs,
            self._nodes,
            self._k1,
            self._k2,
            self._pos,
            self._size,
            cells,
            self._flat(self._start),
            self._flat(self._goal),
            self._km,
            self._scale,
        )

    def move_start(self, cell: Cell) -> None:
        """The robot advanced to ``cell``; k_m grows by h(old start, new start)."""
        new = _cell(cell, self._cost.shape, "cell")
        self._km += kernels.octile(
            self._flat(self._start), self._flat(new), self._cost.shape[2], self._scale
        )
        self._start = new


def plan_on_site(
    site: SiteMaps,
    model: RobotModel,
    weights: PlannerSpec,
    start_xy: tuple[float, float],
    goal_xy: tuple[float, float],
) -> Path:
    """A* between two world points on the site's forbidden space and roughness.

    :class:`NoPath` then names both points in metres as well as cells.
    """
    start = site.terrain.world_to_cell(*start_xy)
    goal = site.terrain.world_to_cell(*goal_xy)
    try:
        return astar(site_edge_costs(site, model, weights), start, goal)
    except NoPath as exc:
        raise in_metres(exc, start_xy, goal_xy) from None


def in_metres(exc: NoPath, start_xy: tuple[float, float], goal_xy: tuple[float, float]) -> NoPath:
    """The same failure, with both ends named in world metres as well as cells."""
    return NoPath(
        f"({start_xy[0]:g}, {start_xy[1]:g}) m, cell {exc.start}",
        f"({goal_xy[0]:g}, {goal_xy[1]:g}) m, cell {exc.goal}",
        exc.reason,
    )


def warm_up() -> None:
    """Run A* (both queues) and D* Lite on a tiny grid: numba compiles their kernels.

    Or loads them from its cache. That first use takes seconds (tens on a loaded
    machine, more with no numba cache yet); done here, before the node joins, it is
    covered by control's join timeout instead of looking like a hung robot in the
    middle of a tick. ``cams run`` calls it once before it starts the robots, so
    that they load the cache instead of each compiling the same kernels at once.
    """
    cost = np.ones((8, 3, 3))
    astar(cost, (0, 0), (2, 2))  # every step costs > 0: the bucket queue
    free = cost.copy()
    free[:, 1, 1] = 0.0
    astar(free, (0, 0), (2, 2))  # free steps: the binary heap
    planner = DStarLite(cost, (0, 0), (2, 2))
    planner.plan()
    planner.update(cost, np.array([[1, 1]]))
    planner.move_start((1, 0))
    planner.plan()
