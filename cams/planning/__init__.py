"""Path search on grid terrain (DESIGN §3): edge costs, A*, and D* Lite.

Tools outside the package call this API, so it is fixed:

- :data:`DIRECTIONS` — the 8 moves (drow, dcol) in the order of axis 0 of every
  edge-cost array; the reverse of direction ``d`` is ``7 - d``.
- :func:`edge_costs_from_nodes` and :func:`edge_costs_from_terrain` build an
  edge-cost array of shape (8, H, W): ``cost[d, r, c]`` is the cost of leaving
  cell (r, c) in direction ``d``, ``inf`` where the move is not allowed.
- :func:`astar` and :class:`DStarLite` search such an array with the same
  8-neighbourhood and the same admissible heuristic, so their answers agree.
- :class:`NoPath` (a ``ValueError``) names start and goal when the goal cannot
  be reached or an end lies in forbidden space.

The heuristic is ``m`` × octile distance in cells, where ``m`` is the smallest
cost per cell of step length anywhere in the array; it is admissible and
consistent for any non-negative cost array (with the terrain cost it is at least
α₂ × the straight-line distance). When ``m > 0``, A* scales it by
(1 - :data:`BUCKET_SLACK`) so that every step's reduced cost is at least
``m`` × slack, and then a ring of buckets that wide is an exact open list with
O(1) operations (Dinitz's rule); otherwise, and if a search outgrows the ring,
it uses the indexed binary heap that D* Lite uses too. The compiled loops live
in :mod:`cams.planning.kernels`, the cost arrays are built in
:mod:`cams.planning.costs` and searched in :mod:`cams.planning.search`.
"""

from cams.planning.costs import (
    DIRECTIONS,
    STEP_LENGTHS,
    changed_cells,
    edge_costs_from_nodes,
    edge_costs_from_terrain,
    forbid,
    site_edge_costs,
)
from cams.planning.search import (
    BUCKET_SLACK,
    DStarLite,
    NoPath,
    Path,
    astar,
    in_metres,
    plan_on_site,
    warm_up,
)

__all__ = [
    "BUCKET_SLACK",
    "DIRECTIONS",
    "STEP_LENGTHS",
    "DStarLite",
    "NoPath",
    "Path",
    "astar",
    "changed_cells",
    "edge_costs_from_nodes",
    "edge_costs_from_terrain",
    "forbid",
    "in_metres",
    "plan_on_site",
    "site_edge_costs",
    "warm_up",
]
