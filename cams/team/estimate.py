"""Travel estimates for behaviours' ``estimate``: the planner's path at a model's speeds.

L-ALLIANCE sets impatience (phi) and acquiescence (lambda) from how long a task
should take. A behaviour's estimate is mostly travel, so this module answers
"how long does a robot of this model take from here to there": A* on the
estimating robot's prior site maps (its navigator's), then the time-optimal
trajectory along that path with the model's limits, the same two steps PP takes
before driving. Where no map or no path is available the straight line at the
model's top speed stands in (a lower bound, so a claimant is never cut short by
an estimate that is too long). Answers are cached per map (by content), model and
end cells: every claim a robot hears asks again for the same few legs, and the
robots of a host with equal maps ask for the same ones. Each leg carries the
terrain energy of its path as well, for a battery's energy-feasible choice
(:meth:`cams.team.behavior.Behavior.energy`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from cams.motion.trajectory import trajectory_from_path
from cams.planning import NoPath
from cams.planning.memo import Recent
from cams.planning.search import plan_on_site
from cams.team.behavior import RobotHandle, straight_time
from cams.team.tally import add
from cams.world.energy import RollingEnergy, flat_energy, path_energy

if TYPE_CHECKING:
    from cams.config.robot_model import RobotModel
    from cams.world.site import SiteMaps


class Leg(NamedTuple):
    """One planned leg: its time at the model's speeds and the terrain energy of its path."""

    seconds: float
    joules: float
    reached: bool = True  # False: no path, the straight line stands in


_legs: Recent[Leg] = Recent(4096)  # per (map, model, planner, end cells, heading)


def travel(
    robot: RobotHandle, model: RobotModel, start: Sequence[float], goal: Sequence[float]
) -> Leg:
    """Time and energy for a robot of ``model`` to drive from ``start`` (x, y[, θ]) to ``goal``.

    Planned on ``robot``'s own prior map (``robot.navigator.site``), so one robot
    estimates a teammate of another model on the map it knows itself. The energy
    is the planner's own, P(φ, k) along the path's cells (:func:`path_energy`);
    where there is no path, that of the straight line on level ground.
    """
    site: SiteMaps | None = getattr(robot.navigator, "site", None)
    if site is None or math.dist(start[:2], goal[:2]) < 1e-6:
        return _straight(model, start, goal)
    terrain = site.terrain
    a = terrain.world_to_cell(float(start[0]), float(start[1]))
    b = terrain.world_to_cell(float(goal[0]), float(goal[1]))
    theta = round(float(start[2]) if len(start) > 2 else 0.0, 1)
    weights = robot.mission.file.planner

    def plan() -> Leg:  # cell to cell: the answer is the key's alone, whoever asks first
        here, there = terrain.cell_to_world(*a), terrain.cell_to_world(*b)
        try:
            path = plan_on_site(site, model, weights, here, there)
            points = np.column_stack(terrain.cell_to_world(path.cells[:, 0], path.cells[:, 1]))
            seconds = float(trajectory_from_path(points, model, start_theta=theta).duration)
            joules = path_energy(
                RollingEnergy.of(model),
                terrain.elevation,
                site.roughness,
                terrain.resolution,
                path.cells,
            )
            return Leg(seconds, joules)
        except NoPath:  # no path: the straight line, marked
            return _straight(model, (*here, theta), there)._replace(reached=False)
        except ValueError:  # a single cell: the straight line
            return _straight(model, (*here, theta), there)

    return _legs.get((site.fingerprint, model.name, weights, a, b, theta), plan)


def _straight(model: RobotModel, start: Sequence[float], goal: Sequence[float]) -> Leg:
    distance = math.dist(start[:2], goal[:2])
    return Leg(straight_time(model, start, goal), flat_energy(RollingEnergy.of(model), distance))


def travel_time(
    robot: RobotHandle, model: RobotModel, start: Sequence[float], goal: Sequence[float]
) -> float:
    """Seconds for a robot of ``model`` to drive from ``start`` (x, y[, theta]) to ``goal``.

    The leg's energy goes to the open tally (:mod:`cams.team.tally`), if any.
    """
    leg = travel(robot, model, start, goal)
    add(leg.joules)
    return leg.seconds


def travel_energy(
    robot: RobotHandle, model: RobotModel, start: Sequence[float], goal: Sequence[float]
) -> float:
    """Joules for a robot of ``model`` to drive from ``start`` to ``goal``: its terrain energy.

    The planner's P(φ, k) along the path it would plan on ``robot``'s own map
    (:func:`travel`); idle power over the time is not in it.
    """
    return travel(robot, model, start, goal).joules


def tour_time(
    robot: RobotHandle, model: RobotModel, start: Sequence[float], stops: Sequence[Sequence[float]]
) -> float:
    """Seconds to visit ``stops`` in order from ``start`` (each leg from rest to rest)."""
    total, here = 0.0, start
    for stop in stops:
        total += travel_time(robot, model, here, stop)
        here = stop
    return total
