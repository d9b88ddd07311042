"""PP's goal checker (issue 19): arrival within tolerance from any initial error, or `missed`.

Property test on the shipped robot models: straight and curved paths of 3–20 m,
the body started up to 1 m and 1 rad off, tracked in closed loop with the robot
file's errors and noise until the Navigator decides. Some examples drop an
obstacle onto the goal while the robot drives: then the goal cannot be reached,
and PP must say `missed` and why. The oracle is the simulated body's true pose,
which PP never sees. Also: `cams plan` prints the outcome and exits on it, takes
negative numbers in list options, and summary.json's final_pose heading is wrapped.
"""

import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import HealthCheck, event, example, given, settings
from hypothesis import strategies as st

from cams.cli import EXIT_INVALID, EXIT_MISSED, EXIT_OK, main
from cams.config.mission import load_mission
from cams.config.robot_model import available_models
from cams.motion.arrival import ATTEMPTS
from cams.motion.navigation import Navigator
from cams.net.messages import State
from cams.runtime.ledger import RobotEntry
from cams.world.sim import Body
from cams.world.site import site_maps

MODELS = sorted(available_models())
START = (3.0, 15.0, 0.0)

MISSION = (
    """
[mission]
id = "arrival"
seed = 19

[terrain]
generator = "flat"
size = [60, 60]
resolution = 0.5
"""
    + "".join(
        f"""
[[robots]]
id = "{name}"
model = "{name}"
start = [3.0, 15.0, 0.0]
behaviors = ["path_planner"]
"""
        for name in MODELS
    )
    + """
[[tasks]]
id = "go"
behavior = "path_planner"
goal = [20.0, 15.0, 0.0]

[[chargers]]  # for the models on a battery
id = "dock"
at = [3.0, 3.0]
"""
)


@pytest.fixture(scope="module")
def mission(tmp_path_factory):
    path = tmp_path_factory.mktemp("arrival") / "missions" / "arrival.toml"
    path.parent.mkdir()
    path.write_text(MISSION)
    return load_mission(path)


def goal_of(length: float, bend: float, heading: float | None) -> tuple[float, ...]:
    """A goal ``length`` m from the start, ``bend`` rad off its heading (0: a straight path)."""
    x, y = START[0] + length * math.cos(bend), START[1] + length * math.sin(bend)
    return (x, y) if heading is None else (x, y, heading)


def drive_until_decided(nav, body, site, drop_at=None):
    """Closed loop at the control rate until PP decides; an obstacle on the goal at ``drop_at``."""
    dt = 1.0 / nav.model.tracking.control_rate
    t, k = 0.0, 0
    limit = 10.0 * nav.trajectory.t_end + 100.0  # far beyond ATTEMPTS corrections
    while nav.arrival is None and t < limit:
        t = k * dt
        if drop_at is not None and t >= drop_at:
            drop_at = None
            x, y = site.terrain.cell_to_world(*np.indices(site.forbidden.shape))
            rock = np.hypot(x - nav.goal[0], y - nav.goal[1]) <= 0.6
            nav.update_map(replace(nav.site, forbidden=nav.site.forbidden | rock), t)
        wl, wr = nav.step(t, body.measured_pose(), dt)
        body.step(wl, wr, dt)
        k += 1
    return t


@settings(
    max_examples=20,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.function_scoped_fixture],
)
@given(
    model_name=st.sampled_from(MODELS),
    length=st.floats(3.0, 20.0),
    bend=st.sampled_from([0.0]) | st.floats(0.25, 0.6) | st.floats(-0.6, -0.25),
    heading=st.none() | st.floats(-math.pi, math.pi),
    offset=st.floats(0.0, 1.0),
    bearing=st.floats(-math.pi, math.pi),
    turn=st.floats(-1.0, 1.0),
    drop=st.sampled_from([None, None, None, 0.7, 1.1]),  # share of the trajectory's time
    seed=st.integers(0, 2**16),
)
@example("atrv-mini", 5.0, 0.0, None, 1.0, -math.pi / 4, 1.0, None, 1)  # the 5 m case
@example("atrv-mini", 3.0, 0.5, 1.5, 1.0, math.pi / 2, -1.0, None, 2)
@example("hauler", 4.0, -0.4, -2.0, 1.0, math.pi, 1.0, None, 3)
@example("hauler", 6.0, 0.0, 0.0, 1.0, 0.3, -1.0, 1.1, 4)  # the goal taken after the end
def test_pp_arrives_within_tolerance_from_any_initial_error_or_says_missed(
    mission, model_name, length, bend, heading, offset, bearing, turn, drop, seed
):
    model = mission.model_of(model_name)
    site = site_maps(mission, model, include_hidden=False)
    nav = Navigator(model, site, mission.file.planner)
    goal = goal_of(length, bend, heading)
    traj = nav.go_to(START, goal, 0.0)
    error = (offset * math.cos(bearing), offset * math.sin(bearing), turn)
    body = Body(model, tuple(s + e for s, e in zip(START, error, strict=True)), seed=seed)
    drop_at = None if drop is None else drop * traj.t_end
    t = drive_until_decided(nav, body, site, drop_at)
    arrival = nav.arrival
    assert arrival is not None, f"undecided after {t:.1f} s"
    event(f"{arrival.status} after {arrival.attempts} corrective attempts")
    tol = model.tracking.goal_tolerance
    if arrival.status == "missed":
        assert drop_at is not None, arrival  # only an obstacle may make the goal impossible
        assert arrival.reason and "forbidden" in arrival.reason
        assert arrival.t >= drop_at
        return
    assert arrival.status == "arrived" and arrival.attempts <= ATTEMPTS
    assert drop_at is None or arrival.t < drop_at  # arrived before the goal was taken
    # the independent oracle: the true pose, which PP never saw, within tolerance plus noise
    slack = 4.0 * model.body.pose_noise
    assert math.dist(body.pose[:2], goal[:2]) <= tol.xy + slack
    assert arrival.distance <= tol.xy
    if heading is not None:
        turned = math.remainder(body.pose[2] - heading, math.tau)
        assert abs(turned) <= math.radians(tol.yaw_deg) + slack / model.geometry.track_width
        assert abs(arrival.heading) <= math.radians(tol.yaw_deg)
    else:
        assert arrival.heading is None


def test_cams_plan_closes_the_gap_and_reports_arrived(tmp_path, capsys):
    """The issue's case: 5 m with a (1, -1, 1) error ended 47 cm off; now it arrives."""
    code = main(
        [
            "plan",
            "missions/quickstart.toml",
            "--robot",
            "scout1",
            "--to",
            "8,3",
            "--initial-error",
            "1,-1,1.0",
            "--out",
            str(tmp_path),
        ]
    )
    out = capsys.readouterr().out
    assert code == EXIT_OK, out
    assert "arrived: residual" in out
    tracked = np.loadtxt(tmp_path / "tracking.csv", delimiter=",", skiprows=1)
    assert math.dist(tracked[-1, 1:3], (8.0, 3.0)) <= 0.05 + 0.02


def test_cams_plan_takes_negative_numbers_and_exits_missed_when_outside(
    tmp_path, capsys, monkeypatch
):
    """``--initial-error -0.6,…`` parses; a missed goal exits EXIT_MISSED and says so."""
    args = ["plan", "missions/quickstart.toml", "--robot", "scout1", "--out", str(tmp_path)]
    assert main([*args, "--to", "8,3,-1.5", "--initial-error", "-0.6,0.4,-2.5"]) == EXIT_OK
    assert "arrived" in capsys.readouterr().out
    # a negative --to / --from is parsed as a number and then judged: off the terrain
    for option, value in (("--to", "-1,3"), ("--from", "-1.5,2,0")):
        extra = [] if option == "--to" else ["--to", "8,3"]
        assert main([*args, option, value, *extra]) == EXIT_INVALID
        err = capsys.readouterr().err
        assert "off the terrain" in err and value.split(",")[0] in err
        assert "expected one argument" not in err
    # no corrective attempt allowed: the 5 m path ends outside the tolerance, as before issue 19
    # (with the reference on its own schedule: the governor would wait for the body)
    monkeypatch.setattr("cams.motion.navigation.ATTEMPTS", 0)
    monkeypatch.setattr("cams.motion.governor.Governor.clock", lambda self, nav, t, pose, dt: t)
    code = main([*args, "--to", "8,3", "--initial-error", "1,-1,1.0"])
    out = capsys.readouterr().out
    assert code == EXIT_MISSED, out
    assert "missed: residual" in out and "corrective attempts" in out


@pytest.mark.parametrize("theta", [15.7, -15.7, math.pi, -math.pi, 3 * math.pi, 0.5])
def test_final_pose_heading_is_wrapped(theta):
    """summary.json's final_pose carries θ in (−π, π] however far the body has turned."""
    entry = RobotEntry("hauler-a")
    fields = dict(v=0.0, omega=0.0, wheels=[0.0, 0.0], distance=1.0, energy=1.0, clearance=None)
    counters = dict(
        task=None, replans=0, takeovers=0, team_sent=0, sent=0, received=0, dropped=0, refused=0
    )
    entry.update(
        State(robot="hauler-a", tick=1, t=0.1, pose=[1.0, 2.0, theta], **fields, **counters)
    )
    x, y, th = entry.summary()["final_pose"]
    assert (x, y) == (1.0, 2.0)
    assert -math.pi < th <= math.pi
    assert math.isclose(math.cos(th), math.cos(theta), abs_tol=1e-12)
    assert math.isclose(math.sin(th), math.sin(theta), abs_tol=1e-12)
