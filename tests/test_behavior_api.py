"""The stable plug-in API (cams.behavior) is the only way in, and the stock behaviours prove it."""

import ast
import math
from pathlib import Path

import pytest

import cams.behavior as api
from cams.config.mission import load_mission
from cams.team.estimate import travel
from cams.team.offline import StandingRobot
from cams.world.kinematics import body_velocity

ROOT = Path(__file__).resolve().parents[1]
STOCK = sorted(p for p in (ROOT / "behaviors").glob("*.py") if p.name != "__init__.py")
STDLIB = {"__future__", "math", "dataclasses", "typing", "collections", "enum"}


def _private_defined(tree: ast.AST) -> set[str]:
    """The ``_names`` a module defines itself: attributes it assigns, functions, class fields."""
    names = set()
    for node in ast.walk(tree):
        targets = []
        if isinstance(node, ast.Assign | ast.AugAssign | ast.AnnAssign):
            targets = node.targets if isinstance(node, ast.Assign) else [node.target]
        for target in targets:
            for t in target.elts if isinstance(target, ast.Tuple) else [target]:
                if isinstance(t, ast.Attribute):
                    names.add(t.attr)
                elif isinstance(t, ast.Name):
                    names.add(t.id)
        if isinstance(node, ast.FunctionDef):
            names.add(node.name)
    return {n for n in names if n.startswith("_")}


@pytest.mark.parametrize("path", STOCK, ids=[p.stem for p in STOCK])
def test_each_stock_behaviour_uses_only_the_stable_api(path):
    tree = ast.parse(path.read_text())
    imported = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            imported.add(node.module)
            if node.module == "cams.behavior":
                assert all(a.name in api.__all__ for a in node.names), path
        elif isinstance(node, ast.Import):
            imported |= {a.name for a in node.names}
    outside = {m for m in imported if m.split(".")[0] not in STDLIB | {"behaviors"}}
    assert outside == {"cams.behavior"}, f"{path.name} imports {outside - {'cams.behavior'}}"
    used = {
        n.attr
        for n in ast.walk(tree)
        if isinstance(n, ast.Attribute) and n.attr.startswith("_") and not n.attr.endswith("__")
    }
    assert used - _private_defined(tree) == set(), f"{path.name} reads another module's privates"


@pytest.fixture(scope="module")
def quickstart():
    mission = load_mission(ROOT / "missions" / "quickstart.toml")
    return StandingRobot(mission, mission.robots[0].id)


def test_a_velocity_command_is_the_wheel_rates_that_drive_it(quickstart):
    got = []
    quickstart.drive = lambda left, right: got.append((left, right))
    quickstart.velocity(0.4, -0.3)
    (left, right), model = got[0], quickstart.model
    # the body's forward kinematics give the command back (an independent formula)
    v, omega = body_velocity(left, right, model.geometry.wheel_radius, model.geometry.track_width)
    assert math.isclose(v, 0.4) and math.isclose(omega, -0.3)


def test_the_map_view_answers_from_the_robots_own_map(quickstart):
    view = quickstart.site_map
    site = quickstart.navigator.site
    x0, y0, x1, y1 = view.extent
    assert view.resolution == site.terrain.resolution and x1 > x0 and y1 > y0
    rows, cols = site.forbidden.nonzero()
    (fx,), (fy,) = site.terrain.cell_to_world(rows[:1], cols[:1])
    assert view.forbidden(fx, fy) and math.isinf(view.cost(fx, fy))
    x, y, _ = quickstart.pose
    assert not view.forbidden(x, y) and 0 < view.cost(x, y) < math.inf
    assert view.roughness(x, y) == quickstart.roughness_at(x, y)
    assert view.known_obstacles() == []  # nothing learnt yet: the prior map
    assert quickstart.teammates == {}  # standing alone: nobody heard


def test_travel_estimates_on_the_robots_own_map(quickstart):
    model, here = quickstart.model, quickstart.pose
    there = (here[0] + 8.0, here[1] + 3.0)
    leg = travel(quickstart, model, here, there)
    assert api.travel_time(quickstart, model, here, there) == leg.seconds
    assert api.travel_energy(quickstart, model, here, there) == leg.joules > 0
    # no faster than the straight line at top speed
    assert leg.seconds >= math.dist(here[:2], there) / model.limits.v_max


def test_cams_testing_runs_a_stock_behaviour_on_the_real_planner_and_body():
    from cams.testing import SimRobot, run_task

    mission = load_mission(ROOT / "missions" / "quickstart.toml")
    dig = next(t for t in mission.tasks if t.behavior == "excavate")
    robot = SimRobot(mission, next(r.id for r in mission.robots if "excavate" in r.behaviors))
    outcome = run_task(robot, dig.id)
    assert (outcome.status, outcome.reason, outcome.progress) == (api.Status.SUCCESS, "done", 1.0)
    assert math.dist(robot.body.pose[:2], dig.site) < 0.5  # the true pose: it drove there
    assert [kind for kind, _ in robot.events] == ["leg_planned", "arrived"]
    with pytest.raises(KeyError, match="has no task 'nope'"):
        run_task(robot, "nope")


def test_teammates_are_each_ones_latest_activity_heard():
    from types import SimpleNamespace

    from cams.net.messages import Activity
    from cams.runtime.estimates import TeamEstimator

    mission = load_mission(ROOT / "missions" / "quickstart.toml")
    node = SimpleNamespace(mission=mission, id="scout1")
    node.estimates = TeamEstimator(node)

    def heard(t, task, progress, pose):
        return Activity(
            robot="scout2",
            t=t,
            task=task,
            behavior=None,
            progress=progress,
            motivation={},
            pose=pose,
        )

    node.estimates.saw(heard(2.0, "dig-pit", 0.25, [1.0, 2.0, 0.5]))
    node.estimates.saw(heard(1.0, None, 0.0, [0.0, 0.0, 0.0]))  # older, heard late: not newer
    robot = StandingRobot(mission, "scout1")
    robot.estimates = node.estimates  # as a robot node has them: the handle's view reads them
    teammates = robot.teammates
    assert teammates == {"scout2": api.Teammate("scout2", 2.0, (1.0, 2.0, 0.5), "dig-pit", 0.25)}
    teammates.clear()  # a copy: the robot's own record stays
    assert list(robot.teammates) == ["scout2"]
