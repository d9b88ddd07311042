"""The reference governor (cams.motion.governor): a degraded body keeps out of forbidden space.

Navigator + simulated body, no zenoh: the wheel commands are scaled before the
body steps, as ``RobotNode.drive`` does under ``cams run --fault ROBOT@S:slow:F``
(F = 0 is a stall). Each closed-loop test also runs with the governor replaced
by a pass-through (the reference on its own schedule, the law's command as
is, as before the governor), to show that the check fails without it.
"""

import math
import shutil

import numpy as np
import pytest
from conftest import ROOT, summary
from pairwise import events

from cams.config.mission import load_mission
from cams.motion import governor as gov
from cams.motion.navigation import Navigator
from cams.motion.trajectory import Trajectory, trajectory_from_path
from cams.net.messages import decode
from cams.net.record import read_recording
from cams.world.sim import Body
from cams.world.site import Clearance, site_maps

MISSION = """
[mission]
id = "gov"
seed = 3

[terrain]
generator = "flat"
size = [40, 40]
resolution = 0.5

[[prohibited]]
id = "mines"
shape = "circle"
center = [10.0, 10.0]
radius = 2.5

[planner]
alpha1 = 0.01
delta = 1.0

[[robots]]
id = "scout"
model = "atrv-mini"
start = [3.0, 9.0, 0.0]
behaviors = ["path_planner"]

[[tasks]]
id = "go"
behavior = "path_planner"
goal = [17.0, 11.0, 0.0]
"""
START, GOAL = (3.0, 9.0, 0.0), (17.0, 11.0)  # the path bends round the minefield


class Passthrough:
    """No governor: the reference keeps its schedule and the law's command goes out as is."""

    def clock(self, nav, t, pose, dt):
        return t

    def sample(self, traj, t):
        return traj.sample(t)

    def command(self, nav, t, ref, pose, dt):
        return nav.controller.command(ref, pose, dt)

    def settle(self, nav):
        pass


@pytest.fixture(scope="module")
def world(tmp_path_factory):
    path = tmp_path_factory.mktemp("gov") / "gov.toml"
    path.write_text(MISSION)
    m = load_mission(path)
    model = m.model_of("scout")
    site = site_maps(m, model, include_hidden=True)
    return m, model, site, Clearance(site)


def navigator(world, governed=True):
    m, model, site, _ = world
    nav = Navigator(model, site, m.file.planner)
    if not governed:
        nav.governor = Passthrough()
    return nav


def drive(world, nav, wheels, t_max, seed=1, start=START, stop_on_arrival=True):
    """Closed loop at the control rate; ``wheels(t)`` is the fault's factor at time t.

    Returns (true poses, times, the trajectory objects seen in order).
    """
    _, model, _, _ = world
    body = Body(model, start, seed=seed)
    dt = 1.0 / model.tracking.control_rate
    poses, times, plans = [], [], [nav.trajectory]
    for k in range(int(round(t_max / dt))):
        t = k * dt
        pose = body.measured_pose()
        if stop_on_arrival and nav.arrived(t, pose):
            break
        wl, wr = nav.step(t, pose, dt)
        body.step(wheels(t) * wl, wheels(t) * wr, dt)
        poses.append(body.pose)
        times.append(t + dt)
        if nav.trajectory is not plans[-1]:
            plans.append(nav.trajectory)
    return np.array(poses), np.array(times), plans


def min_clearance(world, poses):
    clearance = world[3]
    return min(clearance.at(x, y) for x, y, _ in poses)


def slowed(factor, at=1.0):
    return lambda t: factor if t >= at else 1.0


def test_fault_free_tracking_is_untouched(world):
    """Without a fault the governor never acts: the same body path, bit for bit."""
    runs = []
    for governed in (True, False):
        nav = navigator(world, governed)
        first = nav.go_to(START, GOAL, 0.0)
        poses, _, plans = drive(world, nav, slowed(1.0), 80.0)
        runs.append(poses)
        if governed:
            g = nav.governor
            assert (g.holds, g.retimes, g.stalls, g.brakes) == (0, 0, 0, 0)
            assert plans == [first] and nav.arrival.status == "arrived"
            assert g.pop_events() == []
    assert np.array_equal(*runs)
    assert min_clearance(world, runs[0]) > 0.05


@pytest.mark.parametrize("factor", [0.3, 0.1])
def test_a_slowed_body_follows_the_path_and_keeps_out(world, factor):
    """Wheels at 30 % or 10 %: held reference, no corner cut, arrival; without: into the zone."""
    nav = navigator(world)
    nav.go_to(START, GOAL, 0.0)
    poses, times, plans = drive(world, nav, slowed(factor), 400.0)
    assert nav.arrival is not None and nav.arrival.status == "arrived"
    assert nav.arrival.attempts == 0  # the body reached the goal itself, no correction needed
    assert min_clearance(world, poses) > 0.05
    g = nav.governor
    assert g.holds >= 1 and g.stalls == 0 and g.brakes == 0
    # the lag is written into the same trajectory, now and then, not every control step
    assert len(plans) == 1 and 1 <= g.retimes <= times[-1] / gov.RETIME + 1
    assert plans[0].t_start > 10.0  # it started at 0: its schedule now runs that much later
    assert nav.arrival.t - 0.1 <= plans[0].t_end <= nav.arrival.t  # and ends as it rests
    assert plans[0].end_pose[:2] == pytest.approx(GOAL, abs=1e-9)

    nav = navigator(world, governed=False)
    nav.go_to(START, GOAL, 0.0)
    poses, _, _ = drive(world, nav, slowed(factor), 80.0)  # it reaches the bend by then
    assert min_clearance(world, poses) == 0.0  # the law cut the corner into forbidden space


def test_error_stays_within_the_margin(world):
    """The position error against the governed reference stays within the planner's margin."""
    nav = navigator(world)
    nav.go_to(START, GOAL, 0.0)
    m, model, site, _ = world
    body = Body(model, START, seed=4)
    dt = 1.0 / model.tracking.control_rate
    worst = 0.0
    for k in range(int(200.0 / dt)):
        t = k * dt
        pose = body.measured_pose()
        if nav.arrived(t, pose):
            break
        wl, wr = nav.step(t, pose, dt)
        ref = nav.trajectory.sample(t - nav.governor.lag)
        worst = max(worst, math.dist(ref[:2], pose[:2]))
        body.step(0.3 * wl, 0.3 * wr, dt)
    margin = nav.governor.margin
    assert margin == pytest.approx(0.5 * min(m.file.planner.epsilon, m.file.planner.tau))
    assert worst <= margin + 0.05  # one control step and pose noise past it at most


def test_a_stall_stops_the_reference_and_a_recovery_replans_from_the_pose(world):
    """Wheels at 0 from t=3 to t=40: the reference stops, probes back off, then it arrives."""
    nav = navigator(world)
    nav.go_to(START, GOAL, 0.0)
    stalled = lambda t: 0.0 if 3.0 <= t < 40.0 else 1.0  # noqa: E731
    poses, times, plans = drive(world, nav, stalled, 200.0)
    g = nav.governor
    events = [kind for kind, _ in g.pop_events()]
    assert g.stalls == 1 and g.probes >= 2
    assert events.count("reference_stopped") == 1 and events.count("replanned_from_pose") == 1
    assert nav.arrival is not None and nav.arrival.status == "arrived"
    assert min_clearance(world, poses) > 0.05
    during = (times > 3.0) & (times < 40.0)
    assert np.ptp(poses[during, 0]) < 0.05 and np.ptp(poses[during, 1]) < 0.05
    # the stalled robot's plan is a rest until its wheels turn again (probes are turns in place)
    assert [len(tr.table) == 1 for tr in plans] == [False, True, False]
    assert plans[1].end_pose[:2] == pytest.approx(poses[during][-1][:2], abs=0.02)
    assert plans[2].t_start >= 40.0  # the replan: once the wheels turned


def test_a_stall_for_good_keeps_the_robot_standing(world):
    """Wheels at 0 for good: one rest plan, the robot stays, probing at most every 16 s."""
    nav = navigator(world)
    nav.go_to(START, GOAL, 0.0)
    poses, times, plans = drive(world, nav, slowed(0.0, at=3.0), 120.0)
    g = nav.governor
    assert nav.arrival is None  # never missed or arrived: it keeps trying
    assert np.ptp(poses[times > 3.5, 0]) < 0.05
    assert g.stalls == 1 and 4 <= g.probes <= 2 + 120.0 / gov.PROBE[1]
    assert len(plans) == 2 and len(plans[-1].table) == 1  # the first plan, then the rest


def test_a_predicted_entry_brakes_first_and_the_robot_replans_round(world):
    """A reference through the minefield (a stale plan): the brake stops the body outside it."""
    m, model, site, _ = world
    results = {}
    for governed in (True, False):
        nav = navigator(world, governed)
        nav.go_to(START, GOAL, 0.0)  # sets the goal
        nav.trajectory = trajectory_from_path(  # straight through the minefield
            np.array([START[:2], GOAL]), model, start_theta=START[2], t0=0.0
        )
        poses, _, _ = drive(world, nav, slowed(1.0), 80.0)
        results[governed] = (nav, poses)
    nav, poses = results[True]
    assert nav.governor.brakes >= 1
    assert min_clearance(world, poses) > 0.0
    assert nav.arrival is not None and nav.arrival.status == "arrived"
    assert min_clearance(world, results[False][1]) == 0.0


def test_the_brake_ramps_the_command_down_within_the_limits(world):
    """Facing forbidden space within the stopping distance: v and ω fall at a_max and γ_max."""
    m, model, site, _ = world
    nav = navigator(world)
    nav.go_to(START, GOAL, 0.0)
    dt = 1.0 / model.tracking.control_rate
    pose = (6.6, 10.0, 0.0)  # 0.6 m from the margin of the minefield (radius 3 with epsilon)
    nav.trajectory = trajectory_from_path(
        np.array([pose[:2], (14.0, 10.0)]), model, start_theta=0.0, t0=0.0
    )
    nav.controller.reset(0.8, 0.0)
    speeds = []
    for k in range(200):
        nav.step(k * dt, pose, dt)
        speeds.append(nav.controller.v)
        if speeds[-1] == 0.0:
            break
    assert nav.governor.brakes == 1
    steps = np.diff([0.8, *speeds])
    assert np.all(steps <= 1e-12) and np.all(steps >= -model.limits.a_max * dt - 1e-12)
    assert speeds[-1] == 0.0
    assert len(nav.trajectory.table) == 1  # the reference rests where the robot stopped
    assert nav.trajectory.end_pose == pytest.approx(pose)


def test_entering_counts_the_discs_of_forbidden_samples(world):
    """The brake's test is the Clearance one: a sample's disc, not its whole square cell."""
    m, model, site, clearance = world
    g = navigator(world).governor
    nav = navigator(world)
    forbidden = np.argwhere(site.forbidden)
    r, c = forbidden[np.argmin(forbidden[:, 1])]  # the westmost forbidden sample
    x, y = site.terrain.cell_to_world(r, c)
    assert not g._entering(nav, (x - 1.0, y, 0.0), 0.0, 0.0, 0.02)  # standing: nothing ahead
    assert g._entering(nav, (x - 0.6, y, 0.0), 0.8, 0.0, 0.02)  # heading in at speed
    assert not g._entering(nav, (x - 0.6, y, math.pi), 0.8, 0.0, 0.02)  # heading away
    assert not g._entering(nav, (x, y, 0.0), 0.8, 0.0, 0.02)  # inside already: let it out


# Each robot of the quickstart under each wheel fault, three to a run (a Latin square),
# with a stall's end (slow:1) where the mission should go on; the runs end succeeded or
# timed out (a hauler at 10 % cannot haul in time), never hung.
FAULT_RUNS = [
    ("scout1@20:slow:0.3", "scout2@20:stall", "hauler1@60:slow:0.3"),
    ("scout1@20:slow:0.1", "scout2@60:slow:0.3", "hauler1@60:slow:0.1"),
    ("scout1@20:stall", "scout1@60:slow:1", "scout2@60:slow:0.1", "hauler1@60:stall",
     "hauler1@100:slow:1"),
]  # fmt: skip


@pytest.mark.slow
@pytest.mark.parametrize("faults", FAULT_RUNS, ids=lambda f: "+".join(f))
def test_quickstart_under_wheel_faults_keeps_every_robot_out(tmp_path, launch, faults):
    """``cams run`` with slow:0.3, slow:0.1 and stall faults: every min_clearance above 0."""
    mission = tmp_path / "quickstart.toml"  # a path of its own: its processes are ours
    shutil.copy(ROOT / "missions" / "quickstart.toml", mission)
    out = tmp_path / "run"
    args = [a for f in faults for a in ("--fault", f)]
    run = launch(mission, out, "--speed", "max", "--quiet", *args)
    code = run.wait(timeout=600)  # always stops it, and everything it started
    s = summary(out)
    assert code in (0, 1) and s["result"] in ("succeeded", "timeout"), run.output
    robots = {r["id"]: r for r in s["robots"]}
    assert set(robots) == {"scout1", "scout2", "hauler1"}
    for rid, r in robots.items():
        assert r["min_clearance"] is not None and r["min_clearance"] > 0.0, (rid, run.output)
    faulted = {f.split("@")[0] for f in faults if not f.endswith("slow:1")}
    assert max(robots[rid]["distance"] for rid in faulted) > 20.0  # a degraded robot drove
    stalled = {f.split("@")[0] for f in faults if f.endswith(":stall")}
    said = {(e.robot, e.detail["reason"]) for e in events(out, "reference_stopped")}
    assert not stalled or {(rid, "stalled") for rid in stalled} & said, said  # published
    plans: dict[str, list] = {}
    for rec in read_recording(out):
        if rec.key.endswith("/plan"):
            plan = decode("plan", rec.payload)
            plans.setdefault(plan.robot, []).append(plan.table)
    retimed = {  # the same reference later (a re-timing keeps its object): published again
        rid
        for rid, tables in plans.items()
        for a, b in zip(tables, tables[1:], strict=False)
        if (a[0]["x"], a[0]["y"]) == (b[0]["x"], b[0]["y"]) and a[-1]["t"] < b[-1]["t"]
    }
    slowed = {f.split("@")[0] for f in faults if ":slow:0" in f}
    assert not slowed or retimed, slowed  # a lagging body's reference was re-timed, and said


def test_delay_moves_the_schedule_in_place(world):
    """The re-timing: the same object, every sample 2.5 s later, a valid table."""
    m, model, site, _ = world
    traj = trajectory_from_path(np.array([START[:2], (8.0, 4.0), GOAL]), model, start_theta=0.0)
    before = Trajectory(traj.table)
    ts = np.linspace(-1.0, before.t_end + 1.0, 500)
    gov.delay(traj, 2.5)
    assert traj.t_start == before.t_start + 2.5 and traj.t_end == before.t_end + 2.5
    np.testing.assert_allclose(traj.samples(ts + 2.5), before.samples(ts), atol=1e-12)
    assert traj.sample(ts[200] + 2.5) == pytest.approx(before.sample(ts[200]))
    assert Trajectory.from_records(traj.to_records()) == traj
