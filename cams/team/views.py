"""Read-only views a behaviour gets of its robot's world: its own map and its teammates.

A behaviour decides from what its robot knows, never from the truth: the map
PP plans on (the prior map with the obstacles learnt so far, forbidden space
grown by the planner's margins) and the teammates' latest activity broadcasts
(their claims and poses, as heard). Both are views: they answer questions and
hand out copies, so no behaviour can change what PP or ALLIANCE see.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from cams.planning.costs import STEP_LENGTHS, site_edge_costs

Pose = tuple[float, float, float]


@dataclass(frozen=True)
class Teammate:
    """A teammate as last heard: when, where, which task it claims and that task's progress."""

    id: str
    t: float  # simulated time of its latest activity broadcast
    pose: Pose | None  # its pose then (None: it sent none)
    task: str | None  # the task it claims (None: idle)
    progress: float  # that task's progress as it told


class MapView:
    """A robot's own map, read-only: forbidden space, terrain, the planner's cost, obstacles.

    Points are world metres; each question is answered at the nearest grid
    sample (clipped to the grid), as PP does.
    """

    def __init__(self, site: Any, model: Any, weights: Any, prior: Any = None):
        """``site``: the navigator's SiteMaps; ``prior``: before any obstacle was learnt."""
        self._site, self._model, self._weights = site, model, weights
        self._prior = prior if prior is not None else site

    @property
    def resolution(self) -> float:
        """Metres per grid cell."""
        return float(self._site.terrain.resolution)

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """(x_min, y_min, x_max, y_max) of the grid's samples, metres."""
        x0, y0, x1, y1 = self._site.terrain.extent
        return float(x0), float(y0), float(x1), float(y1)

    def _at(self, layer: np.ndarray, x: float, y: float) -> Any:
        return layer[self._site.terrain.world_to_cell(x, y, clip=True)]

    def forbidden(self, x: float, y: float) -> bool:
        """Whether PP never enters (x, y): prohibited, too steep or rough, or a known obstacle."""
        return bool(self._at(self._site.forbidden, x, y))

    def elevation(self, x: float, y: float) -> float:
        """Terrain height (m)."""
        return float(self._at(self._site.terrain.elevation, x, y))

    def roughness(self, x: float, y: float) -> float:
        """Terrain roughness (m)."""
        return float(self._at(self._site.roughness, x, y))

    def slope(self, x: float, y: float) -> float:
        """Terrain slope (rise over run)."""
        return float(self._at(self._site.slope, x, y))

    def cost(self, x: float, y: float) -> float:
        """The planner's cost per cell length of leaving (x, y), its cheapest way (inf: none)."""
        cost = site_edge_costs(self._site, self._model, self._weights)
        r, c = self._site.terrain.world_to_cell(x, y, clip=True)
        per_cell = cost[:, int(r), int(c)] / STEP_LENGTHS
        return float(per_cell.min()) if np.isfinite(per_cell).any() else math.inf

    def known_obstacles(self) -> list[tuple[float, float]]:
        """World points of the cells learnt forbidden since the start (the prior map's aside)."""
        new = np.argwhere(self._site.forbidden & ~self._prior.forbidden)
        if not len(new):
            return []
        xs, ys = self._site.terrain.cell_to_world(new[:, 0], new[:, 1])
        return [(float(x), float(y)) for x, y in zip(xs, ys, strict=True)]
