"""PP end to end in one process: Navigator on real site maps, and the `cams plan` command."""

import math
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))
from test_control import CORNERS, PERFECT, settle_index, track  # noqa: E402

from cams.cli import EXIT_INVALID, EXIT_OK, EXIT_UNREACHABLE, main  # noqa: E402
from cams.config.mission import load_mission  # noqa: E402
from cams.motion.navigation import Navigator, NoPath  # noqa: E402
from cams.motion.trajectory import Trajectory  # noqa: E402
from cams.world.sim import Body  # noqa: E402
from cams.world.site import site_maps  # noqa: E402
from cams.world.terrain import terrain_from_mission  # noqa: E402

MISSION = """
[mission]
id = "pp"
seed = 11

[terrain]
generator = "mars"
size = [60, 60]
resolution = 0.5

[terrain.mars]
relief = 0.5
craters = 1
crater_radius = [2.0, 3.0]
boulders = 4
boulder_radius = [0.2, 0.3]
boulder_height = 0.2

[[prohibited]]
id = "mines"
shape = "circle"
center = [15.0, 15.0]
radius = 3.0

[[hidden_obstacles]]
id = "rock"
shape = "circle"
center = [20.5, 12.0]
radius = 1.0

[planner]
alpha1 = 0.01
delta = 1.5

[[robots]]
id = "scout"
model = "atrv-mini"
start = [3.0, 15.0, 0.0]
behaviors = ["path_planner"]

[[tasks]]
id = "go"
behavior = "path_planner"
goal = [27.0, 15.0, 0.0]
"""


@pytest.fixture
def mission(tmp_path):
    path = tmp_path / "missions" / "pp.toml"
    path.parent.mkdir()
    path.write_text(MISSION)
    return path


def drive(nav, body, site, t0, t1, dt):
    """Closed loop from t0 to t1; returns the true poses."""
    poses = []
    for k in range(int(round((t1 - t0) / dt))):
        t = t0 + k * dt
        wl, wr = nav.step(t, body.measured_pose(), dt)
        body.step(wl, wr, dt, roughness=float(site.at(site.roughness, *body.pose[:2])))
        poses.append(body.pose)
    return np.array(poses)


def test_navigator_avoids_forbidden_space_and_arrives(mission):
    m = load_mission(mission)
    model = m.model_of("scout")
    site = site_maps(m, model, include_hidden=True)
    nav = Navigator(model, site, m.file.planner)
    start, goal = (3.0, 15.0, 0.0), (27.0, 15.0, math.pi / 2)
    traj = nav.go_to(start, goal, t=5.0)
    assert traj.t_start == 5.0
    ref = traj.samples(np.arange(traj.t_start, traj.t_end, 0.01))
    assert not site.at(site.forbidden, ref[:, 0], ref[:, 1]).any()
    slow = site.at(site.slow_zone, ref[:, 0], ref[:, 1])
    assert np.all(ref[slow, 3] <= model.safety.v_safe + 1e-9)
    body = Body(model, start, seed=2)
    dt = 1.0 / model.tracking.control_rate
    poses = drive(nav, body, site, 5.0, traj.t_end + 2.0, dt)
    # the body may stray millimetres into the epsilon margin, never into the minefield
    assert np.hypot(poses[:, 0] - 15.0, poses[:, 1] - 15.0).min() > 3.0 + 0.4
    assert nav.arrived(traj.t_end + 2.0, body.pose)
    assert not nav.arrived(traj.t_end - 1.0, body.pose)
    with pytest.raises(NoPath, match="forbidden"):
        nav.go_to(body.pose, (15.0, 15.0), t=100.0)


def test_stop_replan_and_startup_on_a_discovered_obstacle(mission):
    m = load_mission(mission)
    model = m.model_of("scout")
    prior = site_maps(m, model, include_hidden=False)
    world = site_maps(m, model, include_hidden=True)
    nav = Navigator(model, prior, m.file.planner)
    start, goal = (3.0, 15.0, 0.0), (27.0, 15.0)
    first = nav.go_to(start, goal, t=0.0)
    ref = first.samples(np.arange(0, first.t_end, 0.05))
    assert world.at(world.hidden, ref[:, 0], ref[:, 1]).any()  # the prior plan hits the rock
    body = Body(model, start, seed=3)
    dt = 1.0 / model.tracking.control_rate
    t_seen = 8.0
    drive(nav, body, world, 0.0, t_seen, dt)
    v_seen = first.sample(t_seen)[3]
    stopped = nav.stop(t_seen)
    assert stopped.t_end - t_seen <= v_seen / model.limits.a_max + 1e-9
    drive(nav, body, world, t_seen, stopped.t_end + 1.0, dt)
    nav.set_site(world)
    joined = nav.go_to(body.measured_pose(), goal, t=stopped.t_end + 1.0)
    kinds = [r.kind for r in joined.table]
    assert kinds.count("start") == 1 and "stop" in kinds and "startup" in kinds
    assert Trajectory.from_csv(joined.to_csv()) == joined
    t = np.arange(0.0, joined.t_end, 0.001)
    s = joined.samples(t)
    assert np.all(np.hypot(*np.diff(s[:, :2], axis=0).T) <= model.limits.v_max * 0.001 + 1e-9)
    assert np.all(np.abs(np.diff(s[:, 3])) <= model.limits.a_max * 0.001 + 1e-9)
    after = t >= t_seen
    assert not world.at(world.forbidden, s[after, 0], s[after, 1]).any()
    poses = drive(nav, body, world, stopped.t_end + 1.0, joined.t_end + 2.0, dt)
    assert np.hypot(poses[:, 0] - 20.5, poses[:, 1] - 12.0).min() > 1.0 + 0.4  # the rock
    assert nav.arrived(joined.t_end + 2.0, body.pose)


def test_without_a_trajectory_the_navigator_holds_still(mission):
    m = load_mission(mission)
    model = m.model_of("scout")
    nav = Navigator(model, site_maps(m, model, include_hidden=False), m.file.planner)
    assert nav.step(0.0, (1.0, 1.0, 0.0), 0.02) == (0.0, 0.0)
    assert nav.stop(0.0) is None and not nav.arrived(10.0, (1.0, 1.0, 0.0))


def read_csv(path):
    header = path.read_text().splitlines()[0].split(",")
    return header, np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)


def test_cams_plan_writes_consistent_files(mission, tmp_path, capsys):
    out = tmp_path / "out"
    code = main(
        [
            "plan",
            str(mission),
            "--robot",
            "scout",
            "--to",
            "27,15,1.5",
            "--initial-error",
            "0.3,-0.2,0.2",
            "--out",
            str(out),
        ]
    )
    printed = capsys.readouterr().out
    assert code == EXIT_OK
    for word in ("m in", "energy", "final error", "RMS lateral error"):
        assert word in printed
    header, path = read_csv(out / "path.csv")
    assert header == ["row", "col", "x", "y"]
    assert np.all(np.abs(np.diff(path[:, :2], axis=0)).max(axis=1) == 1)  # 8-neighbours
    assert np.allclose(path[:, 2:], path[:, [1, 0]] * 0.5)
    m = load_mission(mission)
    site = site_maps(m, m.model_of("scout"), include_hidden=False)
    assert not site.forbidden[path[:, 0].astype(int), path[:, 1].astype(int)].any()
    traj = Trajectory.from_csv((out / "trajectory.csv").read_text())
    header, samples = read_csv(out / "samples.csv")
    assert header == ["t", "x", "y", "theta", "v", "omega"]
    assert np.allclose(np.diff(samples[:, 0]), 0.01)
    assert samples[-1, 0] == pytest.approx(traj.t_end, abs=0.01)
    assert np.array_equal(samples[:, 1:], traj.samples(samples[:, 0]))
    header, run = read_csv(out / "tracking.csv")
    assert header == [
        "t",
        "x",
        "y",
        "theta",
        "v",
        "omega",
        "wheel_left",
        "wheel_right",
        "x_e",
        "y_e",
        "theta_e",
    ]
    assert np.allclose(np.diff(run[:, 0]), 1.0 / 50.0)
    assert np.allclose(run[0, 1:4], (3.3, 14.8, 0.2), atol=0.05)
    assert np.hypot(*run[-1, 8:10]) < 0.05 and abs(run[-1, 10]) < math.radians(3)
    assert traj.end_pose[:2] == pytest.approx((27.0, 15.0))


def test_convergence_on_a_planned_path(mission, tmp_path):
    out = tmp_path / "out"
    assert (
        main(["plan", str(mission), "--robot", "scout", "--to", "27,22", "--out", str(out)])
        == EXIT_OK
    )
    traj = Trajectory.from_csv((out / "trajectory.csv").read_text())
    model = load_mission(mission).model_of("scout")
    for offset in CORNERS:
        err = track(model, traj, offset, **PERFECT)
        k = settle_index(err)
        assert k is not None and k / model.tracking.control_rate < 0.6 * traj.duration, offset


def test_cams_plan_unreachable_and_bad_input(mission, tmp_path, capsys):
    code = main(["plan", str(mission), "--robot", "scout", "--to", "15,15", "--out", str(tmp_path)])
    err = capsys.readouterr().err
    assert code == EXIT_UNREACHABLE and "unreachable" in err and "(15, 15)" in err
    assert "forbidden" in err and "Traceback" not in err
    assert (
        main(["plan", str(mission), "--robot", "scout", "--to", "99,1", "--out", str(tmp_path)])
        == EXIT_INVALID
    )
    assert "off the terrain" in capsys.readouterr().err
    assert main(["plan", str(mission), "--robot", "ghost", "--to", "9,1"]) == EXIT_INVALID
    assert "no robot 'ghost'" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exc:
        main(["plan", str(mission), "--robot", "scout", "--to", "9"])
    assert exc.value.code == EXIT_INVALID
    assert terrain_from_mission(load_mission(mission)).shape == (60, 60)
