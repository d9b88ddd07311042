"""Replanning in the loop, in one process: sensor → map change → D* Lite, on the move or stopping.

The robots are the real Navigator on a simulated Body, run on the test mission
``tests/missions/boulder-field.toml``: a boulder field the prior map lacks blocks
the straight route. Every replanned cost is checked against a fresh A* on the
map the robot had then, and every true pose against the boulders themselves.
The last test runs the same mission end to end: ``cams run`` (mission control
and two robot processes on a real zenoh bus), checked from its recording.
"""

import math
from collections import defaultdict
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from conftest import our_processes, summary

from cams.config.mission import Zone, load_mission
from cams.config.robot_model import load_robot_model
from cams.motion.navigation import Navigator
from cams.motion.replanning import WITHIN_REACH, leads_at
from cams.motion.segments import COLUMNS
from cams.motion.trajectory import Trajectory, trajectory_from_path
from cams.net import messages
from cams.net.bus import Bus, BusConfig, Keys, free_endpoint
from cams.net.record import read_recording
from cams.planning import astar, site_edge_costs
from cams.runtime.robot_node import RobotNode
from cams.world.sensing import RangeSensor
from cams.world.sim import Body
from cams.world.site import make_site_maps, site_maps, zone_mask
from cams.world.terrain import terrain_from_mission

MISSION = Path(__file__).parent / "missions" / "boulder-field.toml"
TICK = 0.1


def run(rovers, t0, t1):
    """Ticks of sensing (shared with the team) and control sub-steps from t0 to t1."""
    dt = 1.0 / rovers[0].model.tracking.control_rate
    steps = round(TICK / dt)
    for k in range(round((t1 - t0) / TICK)):
        t = t0 + k * TICK
        for rover in rovers:
            rover.sense(t, [mate for mate in rovers if mate is not rover])
        for rover in rovers:
            rover.steps(t, steps, dt)


class Rover:
    """One robot as the robot node runs it: body, sensor, belief, and PP on the belief."""

    def __init__(self, mission, robot_id, seed):
        self.model = mission.model_of(robot_id)
        terrain = terrain_from_mission(mission)
        self.weights = mission.file.planner
        self.prior = site_maps(mission, self.model, include_hidden=False, terrain=terrain)
        self.truth = site_maps(mission, self.model, include_hidden=True, terrain=terrain)
        self.known = self.prior.forbidden.copy()
        self.nav = Navigator(self.model, self.prior, self.weights)
        self.sensor = RangeSensor(self.model.sensor, self.prior, self.truth)
        self.start = tuple(mission.robot(robot_id).start)
        self.body = Body(self.model, self.start, seed=seed)
        self.changes = []  # (t, belief, ReplanResult)
        self.references = []  # (t, trajectory before the change, trajectory after)
        self.sightings = []  # (t, cells seen by this robot's own sensor)
        self.poses = []

    def learn(self, cells, t):
        """Forbid ``cells`` in the belief and tell PP the map changed."""
        self.known[cells[:, 0], cells[:, 1]] = True
        belief = replace(self.prior, forbidden=self.known.copy())
        before = self.nav.trajectory
        result = self.nav.update_map(belief, t)
        self.changes.append((t, belief, result))
        self.references.append((t, before, self.nav.trajectory))
        return result

    def sense(self, t, mates=()):
        """This tick's sighting: learnt, and shared with ``mates`` as map/obstacles would."""
        seen = self.sensor.sense(self.body.pose)
        if len(seen):
            self.sightings.append((t, seen))
            self.learn(seen, t)
            for mate in mates:
                mate.sensor.forget(seen)
                mate.learn(seen, t)

    def steps(self, t, n, dt):
        for i in range(n):
            wl, wr = self.nav.step(t + i * dt, self.body.measured_pose(), dt)
            self.body.step(wl, wr, dt)
            self.poses.append(self.body.pose)

    def stops(self):
        return [(t, r) for t, _, r in self.changes if r.stopped]

    def joins(self):
        """(t, before, after) of every replan on the move."""
        moving = [r.on_the_move for _, _, r in self.changes]
        return [ref for ref, m in zip(self.references, moving, strict=True) if m]


MAX_STOPS = 3  # per robot per obstacle field (issue 19)


def assert_joined_at_speed(rover):
    """Each replan on the move keeps the reference's position, heading and speed at the join."""
    joins = rover.joins()
    assert joins
    for t, before, after in joins:
        old, new = np.array(before.sample(t)), np.array(after.sample(t))
        assert np.allclose(old[:4], new[:4], rtol=0, atol=1e-9)
        assert old[3] > 0.0  # it did not stop for the plan
        ahead = after.samples(np.arange(t, t + 1.0, 0.01))
        assert ahead[:, 3].min() > 0.0  # nor right after it


@pytest.fixture(scope="module")
def mission():
    return load_mission(MISSION)


def boulders(mission):
    return [(z.center, z.radius) for z in mission.file.hidden_obstacles]


def min_gap(poses, mission):
    """Smallest distance from a true pose to a boulder's edge (metres)."""
    p = np.asarray(poses)[:, :2]
    return min(
        float((np.hypot(p[:, 0] - c[0], p[:, 1] - c[1]) - r).min()) for c, r in boulders(mission)
    )


def assert_fresh_astar(rover):
    """Every replanned cost equals a fresh A* on the map the robot had at that moment."""
    replans = [(b, r) for _, b, r in rover.changes if r.cost_after is not None]
    assert replans
    for belief, r in replans:
        goal = belief.terrain.world_to_cell(*rover.nav.goal[:2])
        fresh = astar(site_edge_costs(belief, rover.model, rover.weights), r.start_cell, goal)
        assert r.cost_after == pytest.approx(fresh.cost, rel=1e-9)
        assert r.cost_after >= r.cost_before - 1e-9  # obstacles only add cost
        assert r.seconds > 0.0


def assert_continuous(traj, model, t1):
    """Reference position, heading and speed have no jumps (sampled every millisecond)."""
    h = 1e-3
    s = traj.samples(np.arange(traj.t_start, t1, h))
    lim = model.limits
    assert np.all(np.hypot(*np.diff(s[:, :2], axis=0).T) <= lim.v_max * h + 1e-9)
    assert np.all(np.abs(np.diff(s[:, 3])) <= lim.a_max * h + 1e-9)
    assert np.all(np.abs(np.diff(s[:, 2])) <= lim.omega_max * h + 1e-9)


def test_scout_replans_round_the_field_on_the_move_and_arrives(mission):
    scout = Rover(mission, "scout", seed=1)
    goal = mission.tasks[0].goal
    first = scout.nav.go_to(scout.start, goal, 0.0)
    ref = first.samples(np.arange(0.0, first.t_end, 0.05))
    assert scout.truth.at(scout.truth.hidden, ref[:, 0], ref[:, 1]).any()  # prior plan: blocked
    t_end = 80.0
    run([scout], 0.0, t_end)
    assert len(scout.stops()) <= MAX_STOPS
    kinds = [kind for _, _, res in scout.changes for kind, _ in res.events()]
    assert kinds[0] == "replanned" and "unreachable" not in kinds
    replanned = [fields for _, _, res in scout.changes for kind, fields in res.events()]
    assert any(f.get("on_the_move") for f in replanned)
    assert_joined_at_speed(scout)
    assert_fresh_astar(scout)
    # never on a boulder, not even with the footprint: the margin epsilon covers it
    assert min_gap(scout.poses, mission) > scout.model.geometry.footprint_radius
    raw = zone_mask(scout.truth.terrain, mission.file.hidden_obstacles)
    cells = scout.truth.terrain.world_to_cell(*np.asarray(scout.poses)[:, :2].T)
    assert not raw[cells].any()
    traj = scout.nav.trajectory
    after = traj.samples(np.arange(0.0, traj.t_end, 0.01))
    assert not scout.truth.at(scout.truth.forbidden, after[:, 0], after[:, 1]).any()
    assert_continuous(traj, scout.model, t_end)
    assert scout.nav.arrived(t_end, scout.body.pose)
    assert scout.nav.arrival.status == "arrived"


def test_an_obstacle_inside_the_stopping_distance_stops_at_a_max_and_is_never_crossed(mission):
    rover = Rover(mission, "scout", seed=2)
    goal = (29.0, 7.0, 0.0)
    traj = rover.nav.go_to(rover.start, goal, 0.0)
    t = 6.0
    rover.steps(0.0, round(t * rover.model.tracking.control_rate), 1 / 50)
    x, y, _, v, _ = traj.sample(t)
    a = rover.model.limits.a_max
    reach = v * v / (2 * a)
    eps = rover.weights.epsilon
    # a rock whose grown margin starts 0.2 m ahead: well inside the stopping distance
    rock = Zone(
        id="rock", kind="boulder", shape="circle", center=(x + 0.2 + eps + 0.5, y), radius=0.5
    )
    assert 0.2 < reach
    sudden = make_site_maps(
        rover.prior.terrain, rover.model, rover.weights, hidden=[rock], include_hidden=True
    )
    r = rover.nav.update_map(sudden, t)
    assert r.stopped and r.stopped_short and r.reason == WITHIN_REACH
    assert r.rest_t - r.stop_t == pytest.approx(v / a)  # as fast as a_max allows
    assert r.start_cell != sudden.terrain.world_to_cell(*r.rest_xy)  # backs out of the margin
    stop_event = dict(r.events())["stop_inserted"]
    assert stop_event["stopped_short"] is True and stop_event["reason"] == WITHIN_REACH
    assert not sudden.forbidden[r.start_cell]
    fresh = astar(
        site_edge_costs(sudden, rover.model, rover.weights),
        r.start_cell,
        sudden.terrain.world_to_cell(*goal[:2]),
    )
    assert r.cost_after == pytest.approx(fresh.cost, rel=1e-9)
    end = rover.nav.trajectory.t_end + 2.0
    rover.steps(t, round((end - t) * 50), 1 / 50)
    p = np.asarray(rover.poses)[:, :2]
    assert np.hypot(p[:, 0] - rock.center[0], p[:, 1] - rock.center[1]).min() > rock.radius
    after = rover.nav.trajectory.samples(np.arange(r.rest_t, end, 0.01))
    assert not zone_mask(sudden.terrain, [rock])[
        sudden.terrain.world_to_cell(after[:, 0], after[:, 1])
    ].any()
    assert_continuous(rover.nav.trajectory, rover.model, end)
    assert rover.nav.arrived(end, rover.body.pose)


def test_cells_seen_while_the_startup_turns_in_place_go_on_from_its_rest(mission):
    """After a stop, the startup turns in place; what it sees then needs no second stop."""
    rover = Rover(mission, "scout", seed=2)
    goal = (29.0, 7.0, 0.0)
    traj = rover.nav.go_to(rover.start, goal, 0.0)
    x, y = traj.sample(6.0)[:2]
    eps = rover.weights.epsilon
    rock = Zone(id="rock", kind="boulder", shape="circle", center=(x + eps + 0.7, y), radius=0.5)
    site = make_site_maps(
        rover.prior.terrain, rover.model, rover.weights, hidden=[rock], include_hidden=True
    )
    first = rover.nav.update_map(site, 6.0)
    assert first.stopped  # within reach: the paper's stop, then a startup
    startup = rover.nav.trajectory
    spins = [r for r in startup.table if r.t > first.rest_t and r.type == 1 and r.params[2] == 0]
    assert spins, "the startup does not turn in place"
    t = 0.5 * (spins[0].t + startup.table[spins[0].seg - 1].t)  # mid-turn: v = 0, omega != 0
    assert startup.sample(t)[3] == 0.0 and startup.sample(t)[4] != 0.0
    # a second rock comes into view on the new way, 4 m on
    ahead = startup.samples(np.arange(t, startup.t_end, 0.05))
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(ahead[:, :2], axis=0).T))])
    far = ahead[np.searchsorted(s, 4.0), :2]
    second = Zone(id="rock-2", kind="boulder", shape="circle", center=tuple(far), radius=0.5)
    belief = make_site_maps(
        rover.prior.terrain, rover.model, rover.weights, hidden=[rock, second], include_hidden=True
    )
    r = rover.nav.update_map(belief, t)
    assert not r.stopped and r.on_the_move and r.join == "rest"
    assert [kind for kind, _ in r.events()] == ["replanned"]
    assert r.t_lead >= spins[0].t > t  # the turn in place goes on to its end first
    new = rover.nav.trajectory
    span = np.arange(0.0, r.t_lead, 0.01)
    assert np.allclose(startup.samples(span), new.samples(span), rtol=0, atol=1e-9)
    fresh = astar(site_edge_costs(belief, rover.model, rover.weights), r.start_cell, r.goal_cell)
    assert r.cost_after == pytest.approx(fresh.cost, rel=1e-9)
    assert_continuous(new, rover.model, new.t_end)
    ref = new.samples(np.arange(r.t_lead, new.t_end, 0.01))
    assert not belief.forbidden[belief.terrain.world_to_cell(ref[:, 0], ref[:, 1])].any()


def test_a_teammate_replans_round_the_shared_field_before_it_sees_it(mission):
    scout = Rover(mission, "scout", seed=3)
    mate = Rover(mission, "surveyor", seed=4)
    scout.nav.go_to(scout.start, mission.tasks[0].goal, 0.0)
    mate.nav.go_to(mate.start, tuple(mission.tasks[1].params.points[0]), 0.0)
    t_end = 90.0
    run([scout, mate], 0.0, t_end)
    assert len(mate.stops()) <= MAX_STOPS and len(scout.stops()) <= MAX_STOPS
    replans = [t for t, _, r in mate.changes if r.cost_after is not None]
    own = [t for t, _ in mate.sightings]
    assert replans and (not own or replans[0] < own[0])  # on shared cells before it saw any
    assert_joined_at_speed(mate)
    assert_fresh_astar(mate)
    assert min_gap(mate.poses, mission) > mate.model.geometry.footprint_radius
    assert mate.nav.arrived(t_end, mate.body.pose)
    assert math.dist(mate.body.pose[:2], mission.tasks[1].params.points[0]) < 0.1


def _recording(out, mission_id):
    """The run's decoded messages: (kind, ident, message) in recording order."""
    keys = Keys(mission_id)
    out_list = []
    for r in read_recording(out):
        if r.payload is None:
            continue
        kind, ident = keys.kind_of(r.key)
        if kind in ("state", "event", "plan", "obstacles"):
            out_list.append((kind, ident, messages.decode(kind, r.payload)))
    return out_list


def _trajectory(plan):
    """The Trajectory of a recorded plan message (rows keyed by the table's columns)."""
    return Trajectory.from_records([[row[c] for c in COLUMNS] for row in plan.table])


def _belief(prior, own, mates, t, include_mates_at_t):
    """Prior map plus own obstacles up to t and teammates' before (or at) t."""
    known = prior.forbidden.copy()
    for msg in own:
        if msg.t <= t + 1e-9:
            known[tuple(np.asarray(msg.cells).T)] = True
    for msg in mates:
        if msg.t < t - 1e-9 or (include_mates_at_t and msg.t <= t + 1e-9):
            known[tuple(np.asarray(msg.cells).T)] = True
    return replace(prior, forbidden=known)


@pytest.mark.slow
def test_end_to_end_the_team_replans_round_the_field_over_zenoh(tmp_path, launch, mission):  # noqa: F811
    out = tmp_path / "run"
    run = launch(MISSION, out, "--speed", "max")
    assert run.wait() == 0, run.output
    assert our_processes(str(MISSION)) == []
    result = summary(out)
    assert result["result"] == "succeeded" and all(t["done"] for t in result["tasks"])
    recorded = _recording(out, mission.id)
    events, states, plans, obstacles = (defaultdict(list) for _ in range(4))
    for kind, ident, msg in recorded:
        if kind == "obstacles":
            obstacles[msg.robot].append(msg)
        else:
            {"event": events, "state": states, "plan": plans}[kind][ident].append(msg)
    model = mission.model_of("scout")
    terrain = terrain_from_mission(mission)
    prior = site_maps(mission, model, include_hidden=False, terrain=terrain)
    truth = site_maps(mission, model, include_hidden=True, terrain=terrain)
    raw = zone_mask(terrain, mission.file.hidden_obstacles)
    robots = {r["id"]: r for r in result["robots"]}
    dt = mission.file.mission.tick
    for rid in ("scout", "surveyor"):
        evs = events[rid]
        kinds = [e.event for e in evs]
        replanned = [e for e in evs if e.event == "replanned"]
        # the summary agrees with the events and the recorded states
        assert robots[rid]["replans"] == len(replanned) > 0
        clearances = [s.clearance for s in states[rid]]
        assert robots[rid]["min_clearance"] == min(clearances) > 0.0
        for e in evs:
            if "clearance" in e.detail:
                assert e.detail["clearance"] >= robots[rid]["min_clearance"]
        assert kinds.count("stop_inserted") <= MAX_STOPS  # one obstacle field
        assert any(e.detail["on_the_move"] for e in replanned)
        assert "unreachable" not in kinds
        # never on a boulder cell of the true map, and the body's path is continuous
        pose = np.array([s.pose for s in states[rid]])
        assert not raw[terrain.world_to_cell(pose[:, 0], pose[:, 1])].any()
        assert not truth.forbidden[terrain.world_to_cell(pose[:, 0], pose[:, 1])].any()
        assert [s.tick for s in states[rid]] == list(range(1, len(states[rid]) + 1))
        step = np.hypot(*np.diff(pose[:, :2], axis=0).T)
        assert step.max() <= 1.1 * model.limits.v_max * dt
        # the first plan, on the prior map, drove straight through the field
        first = _trajectory(plans[rid][0])
        ref = first.samples(np.arange(first.t_start, first.t_end, 0.05))
        assert truth.at(truth.hidden, ref[:, 0], ref[:, 1]).any()
        # the last plan holds the whole drive, a continuous reference clear of the field
        last = _trajectory(plans[rid][-1])
        assert_continuous(last, model, last.t_end)
        ref = last.samples(np.arange(last.t_start, last.t_end, 0.01))
        assert not truth.at(truth.forbidden, ref[:, 0], ref[:, 1]).any()
        # every replanned cost equals a fresh A* on the map the robot had at that moment
        own = obstacles[rid]
        mates = [m for r, ms in obstacles.items() if r != rid for m in ms]
        for e in replanned:
            d = e.detail
            for include in (False, True):
                belief = _belief(prior, own, mates, e.t, include)
                if int((belief.forbidden & ~prior.forbidden).sum()) == d["known"]:
                    break
            else:
                pytest.fail(f"{rid}: no recorded map has the {d['known']} cells of {d}")
            fresh = astar(
                site_edge_costs(belief, model, mission.file.planner),
                tuple(d["from_cell"]),
                tuple(d["to_cell"]),
            )
            assert d["cost_after"] == pytest.approx(fresh.cost, rel=1e-9)
            assert d["seconds"] > 0.0
    # the scout's first replan comes before the field, without a stop
    first = next(e for e in events["scout"] if e.event == "replanned")
    assert first.detail["on_the_move"] and first.detail["at"][0] < 18.0 - 0.6 - 0.5
    # the surveyor replans on the scout's shared cells before it sees the field itself
    seen = [e.t for e in events["surveyor"] if e.event == "obstacle_seen"]
    mate_replan = next(e for e in events["surveyor"] if e.event == "replanned")
    assert not seen or mate_replan.t < seen[0]
    assert obstacles["scout"] and obstacles["scout"][0].t <= mate_replan.t


def test_a_field_that_closes_every_route_stops_the_robot_and_says_why(mission):
    rover = Rover(mission, "scout", seed=5)
    goal = (29.0, 7.0, 0.0)
    traj = rover.nav.go_to(rover.start, goal, 0.0)
    x0, y0, x1, y1 = rover.prior.terrain.extent
    wall = Zone(
        id="wall",
        kind="boulder",
        shape="polygon",
        points=[(20.0, y0 - 1), (21.0, y0 - 1), (21.0, y1 + 1), (20.0, y1 + 1)],
    )
    closed = make_site_maps(
        rover.prior.terrain, rover.model, rover.weights, hidden=[wall], include_hidden=True
    )
    t = 4.0
    r = rover.nav.update_map(closed, t)
    assert r.stopped and r.cost_after is None
    assert "unreachable" in r.unreachable and "(29, 7) m" in r.unreachable
    assert [kind for kind, _ in r.events()] == ["stop_inserted", "unreachable"]
    stopped = rover.nav.trajectory
    assert stopped.t_end == pytest.approx(t + traj.sample(t)[3] / rover.model.limits.a_max)
    assert stopped.sample(stopped.t_end + 10.0)[3:] == (0.0, 0.0)  # it stays at rest
    assert stopped.end_pose[0] < 20.0


WALLED = """
[mission]
id = "walled"
seed = 2
time_limit = 100.0
tick = 0.1

[terrain]
generator = "flat"
size = [24, 48]
resolution = 0.5

[[hidden_obstacles]]
id = "wall"
shape = "polygon"
points = [[14.0, -1.0], [15.0, -1.0], [15.0, 13.0], [14.0, 13.0]]

[[robots]]
id = "r1"
model = "atrv-mini"
start = [2.0, 6.0, 0.0]
behaviors = ["path_planner"]

[[tasks]]
id = "cross"
behavior = "path_planner"
goal = [21.0, 6.0, 0.0]
"""


def test_robot_node_gives_the_task_up_at_rest_when_a_replan_finds_no_way(tmp_path):
    path = tmp_path / "walled.toml"
    path.write_text(WALLED)
    walled = load_mission(path)
    with Bus(Keys(walled.id), BusConfig(mode="peer", listen=(free_endpoint(),))) as bus:
        robot = RobotNode(walled, "r1", bus)
        sent = []
        put = bus.put
        bus.put = lambda key, message: (sent.append(message), put(key, message))
        tick = 0
        while "cross" not in robot.failed and tick < 600:
            tick += 1
            robot.tick(messages.Clock(tick=tick, t=round(tick * 0.1, 9), dt=0.1, sent={}))
    assert "cross" in robot.failed and "cross" not in robot.done
    evs = [m for m in sent if isinstance(m, messages.Event)]
    kinds = [e.event for e in evs]
    assert (
        kinds.index("obstacle_seen")
        < kinds.index("stop_inserted")
        < kinds.index("unreachable")
        < kinds.index("fault")
    )
    fault = evs[kinds.index("fault")]
    assert fault.t >= evs[kinds.index("stop_inserted")].detail["t_rest"] - 1e-9  # at rest first
    states = [m for m in sent if isinstance(m, messages.State)]
    assert abs(states[-1].v) < 0.05 and states[-1].pose[0] < 14.0 - 0.5
    assert min(s.clearance for s in states) > 0.0


@pytest.mark.parametrize("t0", [0.3, 0.7, 2.79, 4.793802245055914])
def test_a_replan_on_the_move_leaves_the_reference_at_the_tick_never_before(t0):
    """A tick's start (clock.t - clock.dt) is a float sum: the reference cut there still counts.

    The row ``insert_stop`` cuts at t ends at prev.t + (t - prev.t), which can be an
    ulp past t: dropped, the lead left the reference at the row before, seconds in
    the past, and the new trajectory ran from where the robot had long left.
    """
    model = load_robot_model(Path(__file__).parents[1] / "robots" / "atrv-mini.toml")
    line = np.array([[0.0, 0.0], [0.5, 0.0], [30.0, 0.0]])
    traj = trajectory_from_path(line, model, start_theta=0.0, t0=t0)
    checked = 0
    for k in range(1, 300):
        t = round(k * 0.1, 9) - 0.1
        if traj.t_start < t < traj.t_end - 3.0:
            leads, _ = leads_at(traj, t, model, 20.0, 0.5, lambda a, b: False)
            assert leads and leads[0].rows[-1].t >= t - 1e-9, (t, leads[0].rows[-1].t)
            checked += 1
    assert checked > 100
