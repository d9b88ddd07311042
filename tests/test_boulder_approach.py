"""Issue 19: hauler-a meets mars-site-prep's hidden boulder field with at most three stops.

The robot node runs in process on a real zenoh bus, ticked by hand, on the
mars-site-prep site itself (same terrain generator and seed, prohibited zones,
hidden obstacles, planner weights; the hauler's own sensor). It starts where
hauler-a drives in the mission, west of the field, and goes to the stage-beacon
goal east of it: the field comes into view a few cells per tick while the
hauler turns in place and while it drives along the field's edge. Every
replanned cost is checked against a fresh A* on the map the robot had then,
rebuilt from the obstacle cells it published.
"""

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from conftest import spied_node, tick_until

from cams.config.mission import load_mission
from cams.net.messages import Event, Obstacles, State
from cams.planning import astar, site_edge_costs
from cams.world.site import site_maps
from cams.world.terrain import terrain_from_mission

MARS = Path(__file__).parents[1] / "missions" / "mars-site-prep.toml"
START = (100.0, 65.2, 0.05)  # hauler-a on its way east, about 20 m before the field
GOAL = (150.0, 70.0, 0.0)  # the stage-beacon goal, beyond the field
MAX_STOPS = 3  # per robot per obstacle field (issue 19)

APPROACH = f"""
[[robots]]
id = "hauler-a"
model = "hauler"
start = {list(START)}
behaviors = ["path_planner"]

[[tasks]]
id = "stage-beacon"
behavior = "path_planner"
goal = {list(GOAL)}
"""


@pytest.fixture(scope="module")
def mission(tmp_path_factory):
    """mars-site-prep's site, planner and field, with hauler-a alone on its approach."""
    site = MARS.read_text().split("[[robots]]")[0]
    path = tmp_path_factory.mktemp("approach") / "approach.toml"
    path.write_text(site + APPROACH)
    return load_mission(path)


@pytest.fixture
def hauler(mission):
    with spied_node(mission, "hauler-a") as (robot, sent):
        yield robot, sent


def test_hauler_meets_the_boulder_field_with_at_most_three_stops(mission, hauler):
    robot, sent = hauler
    tick_until(robot, lambda: "stage-beacon" in robot.done, 4000)
    assert "stage-beacon" in robot.done, "the hauler never reached the beacon"
    assert math.dist(robot.driver.where()[:2], GOAL[:2]) < 0.1
    events = [m for m in sent if isinstance(m, Event)]
    kinds = [e.event for e in events]
    stops = [e for e in events if e.event == "stop_inserted"]
    replanned = [e for e in events if e.event == "replanned"]
    assert kinds.count("obstacle_seen") > 20  # the field came into view a bit at a time
    assert len(stops) <= MAX_STOPS, [e.detail["reason"] for e in stops]
    assert len(replanned) > 20 and "unreachable" not in kinds
    # the sightings while the reference turned in place went on from its rest, no stop
    rest = [e for e in replanned if e.detail.get("join") == "rest"]
    assert rest and all(e.detail["on_the_move"] for e in rest)
    # and where the reference could not be left at once it was followed on first
    moving = [e.detail for e in replanned if e.detail["on_the_move"]]
    assert any(d["t_lead"] > d["t_join"] for d in moving)
    # never inside forbidden space of the true map
    states = [m for m in sent if isinstance(m, State)]
    assert min(s.clearance for s in states) > 0.0
    # every replanned cost is a fresh A* on the map known then: prior + own sightings
    model = mission.model_of("hauler-a")
    prior = site_maps(mission, model, include_hidden=False, terrain=terrain_from_mission(mission))
    seen = [m for m in sent if isinstance(m, Obstacles)]
    for e in replanned:
        known = prior.forbidden.copy()
        for m in seen:
            if m.t <= e.t + 1e-9:
                known[tuple(np.asarray(m.cells).T)] = True
        assert int((known & ~prior.forbidden).sum()) == e.detail["known"]
        belief = replace(prior, forbidden=known)
        fresh = astar(
            site_edge_costs(belief, model, mission.file.planner),
            tuple(e.detail["from_cell"]),
            tuple(e.detail["to_cell"]),
        )
        assert e.detail["cost_after"] == pytest.approx(fresh.cost, rel=1e-9)
