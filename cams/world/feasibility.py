"""Whether a valid mission can be carried out: its points against the prior map.

A mission file can be well formed and still impossible: a robot that starts on
a crater rim or inside a ring of them, a survey point inside a minefield's
margin. The planner would only find out when the robot first plans, as a
timed-out mission; this check builds each robot model's site maps once and says
where, before anything runs. Reachability uses the 8-connected components of
each model's free space: a necessary condition for a path (the planner's
no-corner-cutting rule can only remove moves), so it never rejects a feasible
mission.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from scipy import ndimage

from cams.config.chargers import slot_points, slot_spacing
from cams.config.mission import Mission
from cams.config.params import task_points
from cams.config.schema import Problems
from cams.world.site import SiteMaps, site_maps
from cams.world.terrain import terrain_from_mission


def check_feasible(mission: Mission) -> None:
    """Raise ValidationError naming every start pose and task point in forbidden space.

    A robot's start is checked against its own model's prior map, and must reach
    every point of every task it may do; a task point is checked against the maps
    of every model that could do the task, and is a problem when it is forbidden
    for all of them or no capable robot can reach it.
    """
    problems = Problems(mission.path)
    terrain = terrain_from_mission(mission)
    sites = {
        name: site_maps(mission, model, include_hidden=False, terrain=terrain)
        for name, model in mission.models.items()
    }
    regions = {
        name: ndimage.label(~site.forbidden, structure=np.ones((3, 3), bool))[0]
        for name, site in sites.items()
    }

    def region(model: str, point: tuple[float, ...]) -> int:
        return int(sites[model].at(regions[model], point[0], point[1]))

    for i, robot in enumerate(mission.robots):
        why = _forbidden(sites[robot.model], robot.start)
        if why:
            problems.add(
                f"robots[{i}].start", f"lies in forbidden space for model {robot.model}: {why}"
            )
    for i, task in enumerate(mission.tasks):
        capable = [r for r in mission.robots if task.behavior in r.behaviors]
        models = sorted({r.model for r in capable})
        for key, point in task_points(task):
            reasons = [_forbidden(sites[m], point) for m in models]
            if models and all(reasons):
                problems.add(
                    f"tasks[{i}].{key}",
                    f"lies in forbidden space for every model "
                    f"that can do it ({', '.join(models)}): {reasons[0]}",
                )
            elif capable and not any(
                region(r.model, r.start) == region(r.model, point) > 0 for r in capable
            ):
                problems.add(
                    f"tasks[{i}].{key}",
                    "no robot that can do the task can reach it "
                    f"from its start on the prior map ({', '.join(r.id for r in capable)} "
                    "are walled off by forbidden space)",
                )
    for i, robot in enumerate(mission.robots):
        home = region(robot.model, robot.start)
        cut_off = [
            f"{t.id} ({key})"
            for t in mission.tasks
            if t.behavior in robot.behaviors
            for key, p in task_points(t)  # forbidden points are reported above
            if home and region(robot.model, p) not in (home, 0)
        ]
        if cut_off:
            problems.add(
                f"robots[{i}].start",
                f"walled off by forbidden space for model "
                f"{robot.model}: cannot reach {', '.join(cut_off)}",
            )
    _check_chargers(mission, sites, region, problems)
    problems.raise_if_any()


def _check_chargers(
    mission: Mission,
    sites: dict[str, SiteMaps],
    region: Callable[[str, tuple[float, ...]], int],
    problems: Problems,
) -> None:
    """Each charger slot free and reached by a robot with a battery; each such robot a charger."""
    battery = [(i, r) for i, r in enumerate(mission.robots) if mission.model_of(r.id).battery]
    if not battery:
        return
    models = [mission.model_of(r.id) for _, r in battery]
    spacing = slot_spacing(
        [m.geometry.footprint_radius for m in models], [m.safety.separation for m in models]
    )
    served: set[str] = set()
    for k, charger in enumerate(mission.file.chargers):
        for s, point in enumerate(slot_points(charger, spacing)):
            what = f"slot {s} at [{point[0]:.2f}, {point[1]:.2f}]" if charger.slots > 1 else "it"
            reasons = [_forbidden(sites[r.model], point) for _, r in battery]
            if all(reasons):
                problems.add(
                    f"chargers[{k}].at",
                    f"{what} lies in forbidden space for every robot with a battery: {reasons[0]}",
                )
                continue
            here = {
                r.id for _, r in battery if region(r.model, r.start) == region(r.model, point) > 0
            }
            if not here:
                problems.add(
                    f"chargers[{k}].at",
                    f"no robot with a battery can reach {what} from its start on the prior map "
                    f"({', '.join(r.id for _, r in battery)} are walled off by forbidden space)",
                )
            served |= here
    for i, robot in battery:
        if mission.file.chargers and robot.id not in served:
            problems.add(
                f"robots[{i}].start",
                f"robot {robot.id!r} runs on a battery but can reach no charger on the prior map",
            )


def _forbidden(site: SiteMaps, point: tuple[float, ...]) -> str:
    """Why the point is forbidden on these maps, or "" where it is free."""
    x, y = point[0], point[1]
    if not site.at(site.forbidden, x, y):
        return ""
    if site.at(site.prohibited, x, y):
        nodata = " or the DEM's no-data cells" if site.terrain.nodata is not None else ""
        return f"inside a prohibited zone{nodata} or its epsilon margin"
    return (
        "on challenging terrain (slope or roughness beyond the robot's limits) or within tau of it"
    )
