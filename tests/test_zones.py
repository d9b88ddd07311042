"""Zones at run time (issue 29, item 5): ``cams zone close ID --polygon ...`` and
``cams zone open ID``, by hand and in one open lockstep mission of a real robot process
over real zenoh."""

import pytest
from conftest import summary
from test_operations import Watch

from cams.cli import EXIT_INVALID, EXIT_OK, main
from cams.config.dispatch import closed_zone
from cams.config.mission import load_mission
from cams.config.schema import ValidationError

MISSION = """
[mission]
id = "ops"
seed = 2
time_limit = 3000.0
speed = 4.0
tick = 0.1
end = "open"

[terrain]
generator = "flat"
size = [64, 64]
resolution = 0.5

[[robots]]
id = "r1"
model = "atrv-mini"
start = [2.0, 16.0, 0.0]
behaviors = ["path_planner"]

[[tasks]]
id = "go"
behavior = "path_planner"
goal = [30.0, 16.0, 0.0]
"""
WALL = ["12,8", "16,8", "16,24", "12,24"]  # across the straight way to the goal
BAD = {  # a polygon and mission control's refusal
    ("x", "1,1", "5,5", "5,1", "1,5"): (
        "control/close: zone.points: expected a simple polygon, found edges 0 and 2 crossing"
    ),
    ("x", "1,1", "50,1", "5,5"): (
        "control/close: zone.points[1]: expected a point on the terrain (x in [0, 31.5], "
        "y in [0, 31.5]), found [50.0, 1.0]"
    ),
    ("x", "1,1", "2,2"): (
        "control/close: zone.points: a polygon needs at least 3 distinct points, found 2"
    ),
}


@pytest.fixture
def ops(tmp_path):
    path = tmp_path / "ops.toml"
    path.write_text(MISSION)
    return path


def test_a_zone_is_checked_as_a_mission_files(ops):
    mission = load_mission(ops)
    zone = closed_zone(mission, "wall", [[14, 8], [18, 8], [18, 24]], "control/close")
    assert zone.shape == "polygon" and zone.points == [(14, 8), (18, 8), (18, 24)]
    for (_, *corners), refusal in BAD.items():
        points = [[float(v) for v in c.split(",")] for c in corners]
        with pytest.raises(ValidationError) as exc:
            closed_zone(mission, "x", points, "control/close")
        assert exc.value.problems == [refusal]


def operator(*args, endpoint, code=EXIT_OK):
    assert main([*args, "--connect", endpoint, "--join-timeout", "60"]) == code, args


def inside_wall(s):
    x, y = s.pose[0], s.pose[1]
    return 12.0 < x < 16.0 and 8.0 < y < 24.0


def freed(w):
    """The robot's release by a zone opening (ALLIANCE's ``released`` names a task)."""
    return next(
        (e for e in w.events["r1"] if e.event == "released" and e.detail == {"by": "zone"}), None
    )


@pytest.mark.slow
def test_a_zone_closed_across_the_path_is_driven_round(tmp_path, ops, launch, capsys):
    """The robot sets off for its goal straight across the wall's place; bad polygons are
    refused; the wall closes: no sample of its pose inside the wall after it heard it, and
    it reaches its goal round it. A zone closed round the robot holds it until opened."""
    out = tmp_path / "run"
    run = launch(ops, out, "--quiet")
    ep = run.endpoint
    w = Watch(ep)
    mission = ["--mission", str(ops)]
    try:
        w.until(lambda: w.states["r1"] and w.states["r1"][-1].pose[0] > 3.0, "under way")
        operator("zone", "close", "wall", "--polygon", *WALL, *mission, endpoint=ep)
        capsys.readouterr()
        for (zone, *corners), refusal in BAD.items():
            args = ["zone", "close", zone, "--polygon", *corners, *mission]
            operator(*args, endpoint=ep, code=EXIT_INVALID)
            assert capsys.readouterr().err == f"cams zone close: refused: {refusal}\n"
        operator("zone", "open", "nowhere", *mission, endpoint=ep, code=EXIT_INVALID)
        assert (
            "expected a zone closed or limited (wall), found 'nowhere'" in capsys.readouterr().err
        )
        again = ["zone", "close", "wall", "--polygon", *WALL, *mission]
        operator(*again, endpoint=ep, code=EXIT_INVALID)
        assert "zone 'wall' is closed or limited already" in capsys.readouterr().err
        w.until(lambda: w.event("r1", "zone_closed"), "the robot hears the wall")
        closed = w.event("r1", "zone_closed")
        assert closed.detail == {"zone": "wall", "inside": False}
        w.until(lambda: w.event("r1", "finished"), "the goal reached", limit=300.0)
        x, y = w.states["r1"][-1].pose[:2]
        pen = [f"{x - 1},{y - 1}", f"{x + 1},{y - 1}", f"{x + 1},{y + 1}", f"{x - 1},{y + 1}"]
        operator("zone", "close", "pen", "--polygon", *pen, *mission, endpoint=ep)
        w.until(lambda: w.event("r1", "zone_hold"), "held in the pen")
        operator("zone", "open", "pen", *mission, endpoint=ep)
        w.until(lambda: freed(w), "released as the pen opens")
        operator("zone", "open", "wall", *mission, endpoint=ep)
        operator("mission", "end", *mission, endpoint=ep)
        assert run.wait() == 0, run.output
    finally:
        w.bus.close()
    after = w.after("r1", closed.t)
    assert not any(inside_wall(s) for s in after)
    assert any(12.0 < s.pose[0] < 16.0 for s in after)  # it passed the wall's band after
    assert w.states["r1"][0].pose[0] < 12.0  # it set off on the near side
    hold = w.event("r1", "zone_hold")
    assert hold.detail == {"zone": "pen"} and freed(w).t >= hold.t
    held = [s for s in w.after("r1", hold.t) if s.t < freed(w).t]
    assert held and all(s.v == 0.0 for s in held)  # standing while held
    tasks = {t["id"]: t for t in summary(out)["tasks"]}
    assert tasks["go"]["state"] == "completed"
    assert summary(out)["messages"]["dropped_unauthorized"] >= 5  # 3 bad, 1 unknown, 1 twice


SLOW, V = WALL, 0.25  # the wall's place, limited; the reference cruises at 0.8 m/s
# A state's v is the body's odometry, not the reference: wheel speed noise (5 %) and the
# wheel radius error (2 %) of robots/atrv-mini.toml's [body], and the tracking law's
# catch-up, put it up to about 7 % over the reference (0.838 m/s seen at the 0.8 cruise,
# 0.268 under the cap); 10 % of V is allowed. Ignoring the limit would show 0.8.
TOLERANCE = 0.1 * V
BAD_LIMITS = {  # arguments after the id and mission control's refusal
    ("--speed", "0"): "control/limit: speed: expected a speed in (0, 1] m/s, found 0.0",
    ("--speed", "1.5"): "control/limit: speed: expected a speed in (0, 1] m/s, found 1.5",
    ("--speed", "0.2", "--polygon", "1,1", "2,2"): (
        "control/limit: zone.points: a polygon needs at least 3 distinct points, found 2"
    ),
}


@pytest.mark.slow
def test_a_speed_limit_caps_the_speed_inside_it(tmp_path, ops, launch, capsys):
    """The robot sets off at its cruise speed; ``cams zone limit`` over the band ahead of it
    (bad speeds, a bad polygon and a duplicate id refused, each naming why): no state of
    it inside the polygon after it heard the limit is faster than V, and it reaches its
    goal; ``cams zone open`` lifts the limit."""
    out = tmp_path / "run"
    run = launch(ops, out, "--quiet")
    ep = run.endpoint
    w = Watch(ep)
    mission = ["--mission", str(ops)]
    limit = ["zone", "limit", "slow", "--polygon", *SLOW, "--speed", str(V), *mission]
    try:
        w.until(lambda: w.states["r1"] and w.states["r1"][-1].pose[0] > 3.0, "under way")
        operator(*limit, endpoint=ep)
        capsys.readouterr()
        for args, refusal in BAD_LIMITS.items():
            bad = ["zone", "limit", "x", "--polygon", *SLOW, *args, *mission]
            operator(*bad, endpoint=ep, code=EXIT_INVALID)
            assert capsys.readouterr().err == f"cams zone limit: refused: {refusal}\n"
        operator(*limit, endpoint=ep, code=EXIT_INVALID)
        assert "zone 'slow' is closed or limited already" in capsys.readouterr().err
        w.until(lambda: w.event("r1", "finished"), "the goal reached", limit=300.0)
        operator("zone", "open", "slow", *mission, endpoint=ep)
        w.until(lambda: w.event("r1", "zone_opened"), "the limit lifted")
        operator("mission", "end", *mission, endpoint=ep)
        assert run.wait() == 0, run.output
    finally:
        w.bus.close()
    heard = w.event("r1", "zone_limited")
    assert heard.detail == {"zone": "slow", "speed": V}
    assert w.states["r1"][-1].pose[0] > 16.0 and heard.t < min(
        s.t for s in w.states["r1"] if inside_wall(s)
    )  # it heard the limit before it entered the band, and drove through it
    inside = [s.v for s in w.after("r1", heard.t) if inside_wall(s)]
    assert inside and max(inside) <= V + TOLERANCE
    assert max(s.v for s in w.states["r1"]) > 2.0 * V  # faster where no limit is
    tasks = {t["id"]: t for t in summary(out)["tasks"]}
    assert tasks["go"]["state"] == "completed"
