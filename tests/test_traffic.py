"""Robots are solid: predicted teammates, avoidance, standoffs, whole runs with no contact.

Contacts are checked from the recording by the tests' own pairwise distance
(:mod:`pairwise`), not by the summary alone.
"""

import math
import subprocess
from pathlib import Path

import numpy as np
import pytest
from conftest import CAMS, summary
from pairwise import assert_no_contact, events, poses_by_tick

from cams.config.mission import load_mission
from cams.config.robot_model import load_robot_model
from cams.motion.traffic import (
    MARGIN,
    Mate,
    ahead_of,
    band,
    coasting,
    discs,
    nearest,
    refuge,
    ring_points,
)
from cams.motion.trajectory import trajectory_from_path
from cams.team.offline import StandingRobot
from cams.tools.crowds import crowd, header, wall
from cams.world.terrain import Terrain

ROOT = Path(__file__).resolve().parent.parent


# -- predictions, cells and refuges (no bus) ----------------------------------------------
def test_a_mate_is_predicted_along_its_points_then_rests_at_the_last():
    mate = Mate("m", 0.4, 0.5, 0)
    mate.hear(10.0, (0.0, 0.0), [[1.0, 0.0], [2.0, 0.0], [2.0, 1.0]], 0.5, None, [])
    got = mate.at(np.array([10.0, 10.25, 10.5, 11.25, 12.0, 30.0]))
    assert np.allclose(got, [[0, 0], [0.5, 0], [1, 0], [2, 0.5], [2, 1], [2, 1]])
    assert not mate.still(10.0) and mate.still(11.5)  # from 11.5 s it rests at (2, 1)
    mate.hear(5.0, (9.0, 9.0), [], 0.0, None, [])  # older: changes nothing
    assert mate.pose == (0.0, 0.0)


def test_a_lost_or_silent_mate_is_its_whole_predicted_stretch():
    mate = Mate("m", 0.4, 0.5, 0)
    mate.hear(0.0, (0.0, 0.0), [[1.0, 0.0], [2.0, 0.0]], 1.0, None, [])
    assert len(mate.body(0.5)) == 1  # heard of, predicted: one disc
    assert np.allclose(mate.body(5.0), [[0, 0], [1, 0], [2, 0]])  # past its prediction
    mate.lost = True
    assert mate.still(0.5) and np.allclose(mate.body(0.5), [[0, 0], [1, 0], [2, 0]])
    mate.hear(1.0, (3.0, 3.0), [], 0.0, None, [])  # heard again: it is back, at rest
    assert not mate.lost and np.allclose(mate.body(9.0), [[3, 3]])


def test_discs_and_bands_hold_exactly_the_cells_within_their_radius():
    res, origin, shape = 0.5, (1.0, -2.0), (40, 60)
    grid = Terrain(np.zeros(shape), res, origin)
    rows, cols = np.indices(shape)
    xs, ys = origin[0] + cols * res, origin[1] + rows * res
    centres = np.array([[6.0, 3.0], [20.0, 10.0], [-5.0, 0.0]])
    got = discs(grid, centres, 1.3)
    want = np.zeros(shape, bool)
    for x, y in centres:
        want |= np.hypot(xs - x, ys - y) <= 1.3
    assert (got == want).all() and got.any()
    route = np.array([[2.0, 0.0], [22.0, 0.0]])  # a straight band: |y| <= 1 along x in [1, 23]
    way = band(grid, route, 1.0)
    seg = np.hypot(np.clip(xs, 2.0, 22.0) - xs, ys)  # distance to the segment
    assert (way == (seg <= 1.0)).all()


def test_a_refuge_is_the_nearest_free_cell_by_steps_through_passable_ground():
    passable = np.ones((9, 9), bool)
    passable[:, 4] = False  # a wall down the middle...
    passable[8, 4] = True  # ...with a gap at the bottom
    free = np.zeros((9, 9), bool)
    free[0, 5] = True  # straight across the wall: 1 cell as the crow flies, far by steps
    free[0, 0] = True  # on this side: 3 steps up
    assert refuge(passable, free, (3, 3)) == (0, 0)
    free[0, 0] = False
    assert refuge(passable, free, (3, 3)) == (0, 5)  # round through the gap
    passable[8, 4] = False
    assert refuge(passable, free, (3, 3)) is None
    assert refuge(passable, free, (0, 5)) == (0, 5)


def test_nearest_and_ring_points():
    ring = ring_points((1.0, 2.0), 3.0, 12)
    assert np.allclose(np.hypot(ring[:, 0] - 1.0, ring[:, 1] - 2.0), 3.0)
    d = nearest(np.array([[0.0, 0.0], [10.0, 0.0]]), np.array([[3.0, 4.0], [10.0, 1.0]]))
    assert np.allclose(d, [5.0, 1.0])
    assert np.isinf(nearest(np.zeros((2, 2)), np.empty((0, 2)))).all()


def test_ahead_samples_the_reference_and_is_empty_at_rest():
    model = load_robot_model(ROOT / "robots" / "atrv-mini.toml")
    traj = trajectory_from_path(np.array([[0.0, 0.0], [10.0, 0.0]]), model, start_theta=0.0)
    ahead, dt = ahead_of(traj, 2.0, 0.5)
    assert len(ahead) == 8 and dt == pytest.approx(4.5 / 8)
    want = traj.samples(2.0 + dt * np.arange(1, 9))[:, :2]
    assert np.allclose(ahead, want)
    assert ahead_of(traj, traj.t_end, 0.5) == ([], 0.0)
    assert ahead_of(None, 0.0, 0.5) == ([], 0.0)


def test_a_body_driven_without_pp_is_predicted_on_its_arc():
    straight, dt = coasting((1.0, 2.0, 0.0), 0.5, 0.0, 0.5)
    t = dt * np.arange(1, 9)
    assert np.allclose(straight, np.column_stack([1.0 + 0.5 * t, np.full(8, 2.0)]))
    arc, _ = coasting((0.0, 0.0, 0.0), 1.0, 0.5, 0.5)  # a circle of radius 2 round (0, 2)
    assert np.allclose(np.hypot(*(np.array(arc) - [0.0, 2.0]).T), 2.0)
    assert np.allclose(np.arctan2(*(np.array(arc) - [0.0, 2.0]).T[::-1]) + np.pi / 2, 0.5 * t)


def test_a_standoff_keeps_both_footprints_and_the_separation_apart(tmp_path):
    alone = traffic_mission(tmp_path, "alone", [("solo", (2, 2, 0), (3, 3), "path_planner")])
    robot = StandingRobot(load_mission(alone), "solo")  # an atrv-mini alone on flat ground
    point = (8.0, 8.0)
    x, y = robot.standoff(point, 1.0, 0.7)
    res = robot.navigator.site.terrain.resolution
    want = robot.model.geometry.footprint_radius + 1.0 + 0.7 + MARGIN + 1.5 * res
    assert math.dist((x, y), point) == pytest.approx(want)
    seen_from = robot.pose[:2]
    others = ring_points(point, want)
    assert math.dist((x, y), seen_from) <= np.hypot(*(others - seen_from).T).min() + 1e-9


# -- whole runs over zenoh -----------------------------------------------------------------
#: Built-in behaviours that each drive to one point: one per robot, so each takes its own.
DRIVERS = {
    "path_planner": "goal = [{x}, {y}, {th}]",
    "return_to_base": "goal = [{x}, {y}, {th}]",
    "survey": "params = {{ points = [[{x}, {y}]] }}",
    "excavate": "site = [{x}, {y}]\nwork = 0.5",
}


def traffic_mission(tmp: Path, name: str, robots, *, zones="", size=(40, 80), limit=400.0):
    """A flat mission: ``robots`` as (id, start, goal, behaviour); zones as TOML text."""
    lines = [header(name, *size, limit=limit), zones]
    for rid, start, goal, behavior in robots:
        lines.append(
            f'[[robots]]\nid = "{rid}"\nmodel = "atrv-mini"\nstart = {list(start)}\n'
            f'behaviors = ["{behavior}"]\n'
        )
        x, y, th = (*goal, 0.0)[:3]
        place = DRIVERS[behavior].format(x=x, y=y, th=th)
        lines.append(f'[[tasks]]\nid = "{rid}-go"\nbehavior = "{behavior}"\n{place}\n')
    path = tmp / f"{name}.toml"
    path.write_text("\n".join(lines))
    return path


def run_ok(launch, mission: Path, out: Path, *args, env=None) -> dict:
    run = launch(mission, out, "--speed", "max", "--quiet", *args, env=env)
    code = run.wait(timeout=600)
    result = summary(out)
    assert code == 0 and result["result"] == "succeeded", run.output
    return result


@pytest.mark.slow
def test_head_on_in_a_one_robot_corridor_one_waits_in_the_passing_bay(tmp_path, launch):
    zones = (
        wall("south", 0, 0, 40, 7)
        + wall("north-west", 0, 9, 18, 20)
        + wall("north-east", 22, 9, 40, 20)
        + wall("bay-roof", 18, 12.5, 22, 20)
    )
    mission = traffic_mission(
        tmp_path,
        "corridor",
        [
            ("east", (3, 8, 0), (37, 8, 0), "path_planner"),
            ("west", (37, 8, math.pi), (3, 8, math.pi), "return_to_base"),
        ],
        zones=zones,
        size=(40, 80),
    )
    out = tmp_path / "run"
    run_ok(launch, mission, out)
    worst = assert_no_contact(out, mission)
    assert min(worst.values()) >= 0.5  # [safety] separation kept between the surfaces
    aside = events(out, "step_aside")
    assert aside and {e.robot for e in aside} == {"west"}  # listed later: it makes way
    x, y = aside[0].detail["to"]
    assert 18.0 < x < 22.0 and y > 9.0  # into the bay
    assert not events(out, "deadlock")


@pytest.mark.slow
def test_four_robots_crossing_at_one_point(tmp_path, launch):
    c = 10.0
    robots = [
        ("a", (2, c, 0), (18, c, 0), "path_planner"),
        ("b", (c, 2, math.pi / 2), (c, 18, math.pi / 2), "return_to_base"),
        ("c", (18, c + 0.3, math.pi), (2, c + 0.3), "survey"),
        ("d", (c + 0.3, 18, -math.pi / 2), (c + 0.3, 2), "excavate"),
    ]
    mission = traffic_mission(tmp_path, "crossing", robots, size=(41, 41))
    out = tmp_path / "run"
    run_ok(launch, mission, out)
    worst = assert_no_contact(out, mission)
    assert min(worst.values()) > 0.0
    assert events(out, "traffic_stop")  # they did meet: someone let another past
    assert not events(out, "deadlock")


@pytest.mark.slow
def test_a_robot_working_on_the_way_is_gone_around(tmp_path, launch):
    robots = [
        ("runner", (2, 10, 0), (28, 10, 0), "path_planner"),
        ("digger", (15, 10, 0), (15, 10), "excavate"),
    ]
    mission = traffic_mission(tmp_path, "parked", robots, size=(41, 61))
    text = mission.read_text().replace("work = 0.5", "work = 60.0")  # digs while it passes
    mission.write_text(text)
    out = tmp_path / "run"
    run_ok(launch, mission, out)
    worst = assert_no_contact(out, mission)
    assert worst["digger", "runner"] >= 0.5
    around = [e for e in events(out, "replanned") if e.robot == "runner"]
    assert around and around[0].detail["teammate"] == "digger"


@pytest.mark.slow
def test_a_robot_killed_crossing_the_way_is_an_obstacle_where_it_may_have_stopped(tmp_path, launch):
    robots = [
        ("runner", (2, 10, 0), (28, 10, 0), "path_planner"),
        ("victim", (15, 3, math.pi / 2), (15, 17, math.pi / 2), "return_to_base"),
    ]
    mission = traffic_mission(tmp_path, "killed", robots, size=(41, 61), limit=120.0)
    out = tmp_path / "run"
    run = launch(mission, out, "--speed", "max", "--quiet", "--kill", "victim@6")
    run.wait(timeout=600)  # fails: nobody else can drive the victim's way
    result = summary(out)
    assert next(t for t in result["tasks"] if t["id"] == "runner-go")["done"], run.output
    ticks = poses_by_tick(out)
    body = [p["victim"] for p in ticks.values() if "victim" in p][-1]
    assert 4.0 < body[1] < 12.0  # killed on its way across the runner's line
    runner = [p["runner"] for p in ticks.values() if "runner" in p]
    closest = min(math.dist(p[:2], body[:2]) for p in runner)
    assert closest - 0.8 >= 0.5  # surfaces kept apart by the separation, from the body
    assert result["collisions"] == 0


@pytest.mark.parametrize("kind", ["dump", "pass", "corridors", "crossing"])
def test_the_traffic_benchmark_generates_valid_crowds(tmp_path, kind):
    path = tmp_path / f"{kind}.toml"
    path.write_text(crowd(kind, 8, 1))
    done = subprocess.run([*CAMS, "validate", str(path)], capture_output=True, text=True)
    assert done.returncode == 0, done.stdout + done.stderr
    assert len(load_mission(path).robots) == 8


@pytest.mark.slow
def test_the_hauler_loads_beside_the_digger_at_a_standoff(tmp_path, launch):
    site = (20.0, 10.0)
    mission = traffic_mission(
        tmp_path, "standoff", [("digger", (12, 10, 0), site, "excavate")], size=(41, 61)
    )
    text = mission.read_text().replace("work = 0.5", "work = 60.0")
    text += (
        '[[robots]]\nid = "hauler"\nmodel = "hauler"\nstart = [4.0, 4.0, 0.0]\n'
        'behaviors = ["haul"]\n\n[[tasks]]\nid = "haul"\nbehavior = "haul"\n'
        f"site = [{site[0]}, {site[1]}]\nwork = 10.0\n"
        'params = { source = "digger-go", dump = [6.0, 16.0] }\n'
    )
    mission.write_text(text)
    out = tmp_path / "run"
    run_ok(launch, mission, out)
    dug = next(e.t for e in events(out, "finished") if e.task == "digger-go")
    loads = [e.t for e in events(out, "arrived") if e.robot == "hauler"]
    assert loads and loads[0] < dug  # it came to load beside the digger while it dug
    spec = load_mission(mission)
    hauler, digger = spec.model_of("hauler"), spec.model_of("digger")
    apart = hauler.geometry.footprint_radius + digger.geometry.footprint_radius
    apart += max(hauler.safety.separation, digger.safety.separation)
    ticks = poses_by_tick(out).values()
    beside = [
        p
        for p in ticks
        if {"digger", "hauler"} <= p.keys() and math.dist(p["digger"][:2], site) < 0.2
    ]
    assert beside and min(math.dist(p["hauler"][:2], p["digger"][:2]) for p in beside) >= apart
    assert_no_contact(out, mission)


@pytest.mark.slow
def test_a_goal_held_by_a_stalled_robot_is_given_up_not_waited_for(tmp_path, launch):
    robots = [
        ("runner", (2, 10, 0), (15, 10, 0), "path_planner"),
        ("stuck", (15.6, 10, 0), (28, 10, 0), "path_planner"),
    ]
    mission = traffic_mission(tmp_path, "stalled", robots, size=(41, 61), limit=120.0)
    out = tmp_path / "run"
    run = launch(mission, out, "--speed", "max", "--quiet", "--fault", "stuck@0.2:stall")
    run.wait(timeout=600)  # fails: neither goal can be had
    blocked = [e for e in events(out, "goal_blocked") if e.robot == "runner"]
    assert blocked and "stuck" in blocked[0].detail["reason"], run.output
    failed = [e for e in events(out, "fault") if e.robot == "runner"]
    assert failed and failed[0].t < 60.0  # given up after its patience, not at the time limit
    assert not [e for e in events(out, "step_aside") if e.robot == "stuck"]  # it cannot
    assert summary(out)["collisions"] == 0
