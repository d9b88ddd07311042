"""Travel-time estimates for behaviours' ``estimate``: the planner's path at a model's speeds.

L-ALLIANCE sets impatience (phi) and acquiescence (lambda) from how long a task
should take. A behaviour's estimate is mostly travel, so this module answers
"how long does a robot of this model take from here to there": A* on the
estimating robot's prior site maps (its navigator's), then the time-optimal
trajectory along that path with the model's limits, the same two steps PP takes
before driving. Where no map or no path is available the straight line at the
model's top speed stands in (a lower bound, so a claimant is never cut short by
an estimate that is too long). Answers are cached per map, model and end cells:
every claim a robot hears asks again for the same few legs.
"""

from __future__ import annotations

import math
from collections import OrderedDict
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from cams.motion.trajectory import trajectory_from_path
from cams.planning import NoPath
from cams.planning.search import plan_on_site
from cams.team.behavior import RobotHandle, straight_time

if TYPE_CHECKING:
    from cams.config.robot_model import RobotModel
    from cams.world.site import SiteMaps

_CACHE_SIZE = 4096
_cache: OrderedDict[tuple, float] = OrderedDict()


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
    theta = float(start[2]) if len(start) > 2 else 0.0
    key = (id(site), model.name, a, b, round(theta, 1))
    if key in _cache:
        _cache.move_to_end(key)
        return _cache[key]
    try:
        path = plan_on_site(site, model, robot.mission.file.planner, start[:2], goal[:2])
        xs, ys = terrain.cell_to_world(path.cells[:, 0], path.cells[:, 1])
        points = np.vstack([start[:2], np.column_stack([xs, ys])[1:-1], goal[:2]])
        seconds = float(trajectory_from_path(points, model, start_theta=theta).duration)
    except (NoPath, ValueError):  # no path, or a point off the map: the straight line
        seconds = straight_time(model, start, goal)
    _cache[key] = seconds
    if len(_cache) > _CACHE_SIZE:
        _cache.popitem(last=False)
    return seconds


def tour_time(
    robot: RobotHandle, model: RobotModel, start: Sequence[float], stops: Sequence[Sequence[float]]
) -> float:
    """Seconds to visit ``stops`` in order from ``start`` (each leg from rest to rest)."""
    total, here = 0.0, start
    for stop in stops:
        total += travel_time(robot, model, here, stop)
        here = stop
    return total
