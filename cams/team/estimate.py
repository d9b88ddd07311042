"""Travel-time estimates for behaviours' ``estimate``: the planner's path at a model's speeds.

L-ALLIANCE sets impatience (phi) and acquiescence (lambda) from how long a task
should take. A behaviour's estimate is mostly travel, so this module answers
"how long does a robot of this model take from here to there": A* on the
estimating robot's prior site maps (its navigator's), then the time-optimal
trajectory along that path with the model's limits, the same two steps PP takes
before driving. Where no map or no path is available the straight line at the
model's top speed stands in (a lower bound, so a claimant is never cut short by
an estimate that is too long). Answers are cached per map (by content), model and
end cells: every claim a robot hears asks again for the same few legs, and the
robots of a host with equal maps ask for the same ones.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from cams.motion.trajectory import trajectory_from_path
from cams.planning import NoPath
from cams.planning.memo import Recent
from cams.planning.search import plan_on_site
from cams.team.behavior import RobotHandle, straight_time

if TYPE_CHECKING:
    from cams.config.robot_model import RobotModel
    from cams.world.site import SiteMaps

_legs: Recent[float] = Recent(4096)  # seconds per (map, model, planner, end cells, heading)


def travel_time(
    robot: RobotHandle, model: RobotModel, start: Sequence[float], goal: Sequence[float]
) -> float:
    """Seconds for a robot of ``model`` to drive from ``start`` (x, y[, theta]) to ``goal``.

    Planned on ``robot``'s own prior map (``robot.navigator.site``), so one robot
    estimates a teammate of another model on the map it knows itself.
    """
    site: SiteMaps | None = getattr(robot.navigator, "site", None)
    if site is None or math.dist(start[:2], goal[:2]) < 1e-6:
        return straight_time(model, start, goal)
    terrain = site.terrain
    a = terrain.world_to_cell(float(start[0]), float(start[1]))
    b = terrain.world_to_cell(float(goal[0]), float(goal[1]))
    theta = round(float(start[2]) if len(start) > 2 else 0.0, 1)
    weights = robot.mission.file.planner

    def plan() -> float:  # cell to cell: the answer is the key's alone, whoever asks first
        here, there = terrain.cell_to_world(*a), terrain.cell_to_world(*b)
        try:
            path = plan_on_site(site, model, weights, here, there)
            points = np.column_stack(terrain.cell_to_world(path.cells[:, 0], path.cells[:, 1]))
            return float(trajectory_from_path(points, model, start_theta=theta).duration)
        except (NoPath, ValueError):  # no path, or a single cell: the straight line
            return straight_time(model, (*here, theta), there)

    return _legs.get((site.fingerprint, model.name, weights, a, b, theta), plan)


def tour_time(
    robot: RobotHandle, model: RobotModel, start: Sequence[float], stops: Sequence[Sequence[float]]
) -> float:
    """Seconds to visit ``stops`` in order from ``start`` (each leg from rest to rest)."""
    total, here = 0.0, start
    for stop in stops:
        total += travel_time(robot, model, here, stop)
        here = stop
    return total
