"""Stock behaviours on in-process robot handles: a line navigator, then the real PP and body."""

import math
from dataclasses import replace
from pathlib import Path

import pytest

from behaviors.excavate import Excavate
from behaviors.haul import Haul
from behaviors.path_planner import PathPlanner
from behaviors.return_to_base import ReturnToBase
from behaviors.survey import Survey, SurveyParams
from cams.behavior import Navigation, RobotHandle, Status, installed_behaviors, load_behavior
from cams.config.mission import TaskSpec, load_mission
from cams.motion.navigation import Navigator
from cams.motion.traffic import MARGIN
from cams.world.sim import Body
from cams.world.site import site_maps
from cams.world.terrain import terrain_from_mission

ROOT = Path(__file__).resolve().parents[1]
DT = 0.05
PP_DT = 0.02  # the robot files' control rate, 50 Hz


class LineNavigator:
    """Turn towards the goal and drive straight: a real unicycle law, not a planner."""

    def __init__(self, robot, blocked=()):
        self.robot, self.blocked, self.goal = robot, list(blocked), None

    def go_to(self, pose, goal, t):
        for bx, by, br in self.blocked:
            if math.dist(goal[:2], (bx, by)) < br:
                raise ValueError(f"no path from {pose[:2]} to {goal[:2]}: goal is blocked")
        self.goal = tuple(goal)
        dist = math.dist(pose[:2], goal[:2])
        return type("Leg", (), {"duration": dist / self.robot.model.limits.v_max})()

    def step(self, t, pose, dt):
        lim, geo = self.robot.model.limits, self.robot.model.geometry
        dx, dy = self.goal[0] - pose[0], self.goal[1] - pose[1]
        bearing = math.atan2(dy, dx) - pose[2]
        err = math.atan2(math.sin(bearing), math.cos(bearing))
        v = min(lim.v_max, math.hypot(dx, dy) / dt) * max(0.0, math.cos(err))
        w = max(-lim.omega_max, min(lim.omega_max, 4.0 * err))
        r, d = geo.wheel_radius, geo.track_width
        return (2 * v - d * w) / (2 * r), (2 * v + d * w) / (2 * r)

    def arrived(self, t, pose):
        return self.goal is not None and math.dist(pose[:2], self.goal[:2]) < 0.05

    def stop(self, t):
        self.goal = None


class Robot:
    """The RobotHandle parts every in-process robot shares: wheels, progress, events."""

    def __init__(self, mission, robot_id):
        self.id, self.mission = robot_id, mission
        self.model = mission.model_of(robot_id)
        self.time = 0.0
        self.wheels = (0.0, 0.0)
        self.progress: dict[str, float] = {}
        self.events: list[tuple[str, dict]] = []

    teammates: dict = {}  # alone
    site_map = None  # these robots' behaviours read no map

    def drive(self, wheel_left, wheel_right):
        self.wheels = (wheel_left, wheel_right)

    def velocity(self, v, omega):
        r, d = self.model.geometry.wheel_radius, self.model.geometry.track_width
        self.drive((2 * v - d * omega) / (2 * r), (2 * v + d * omega) / (2 * r))

    def task_progress(self, task_id):
        return self.progress.get(task_id, 0.0)

    def emit(self, kind, **fields):
        self.events.append((kind, fields))

    def standoff(self, point, other_radius, other_separation=0.0):
        """On open ground: the point of the standoff circle nearest this robot."""
        reach = self.model.geometry.footprint_radius + other_radius + MARGIN
        reach += max(self.model.safety.separation, other_separation) + 0.75  # 1.5 cells of 0.5 m
        dx, dy = self.pose[0] - point[0], self.pose[1] - point[1]
        norm = math.hypot(dx, dy) or 1.0
        return point[0] + reach * dx / norm, point[1] + reach * dy / norm


class LineRobot(Robot):
    """Exact unicycle integration of the wheel commands, the line navigator, even roughness."""

    def __init__(self, mission, robot_id, *, roughness=0.0, blocked=()):
        super().__init__(mission, robot_id)
        self.pose = tuple(mission.robot(robot_id).start)
        self.navigator = LineNavigator(self, blocked)
        self.roughness = roughness
        self.trail = [self.pose]

    def roughness_at(self, x, y):
        return self.roughness

    def advance(self, dt):
        r, d = self.model.geometry.wheel_radius, self.model.geometry.track_width
        wl, wr = self.wheels
        v, w = r * (wl + wr) / 2, r * (wr - wl) / d
        x, y, th = self.pose
        self.pose = (x + v * math.cos(th) * dt, y + v * math.sin(th) * dt, th + w * dt)
        self.time += dt
        self.trail.append(self.pose)


class BodyRobot(Robot):
    """The real PP (cams.motion.navigation.Navigator) on the prior map and the simulated body."""

    def __init__(self, mission, robot_id, site):
        super().__init__(mission, robot_id)
        self.site = site
        self.body = Body(self.model, tuple(mission.robot(robot_id).start), seed=3)
        self.navigator = Navigator(self.model, site, mission.file.planner)
        self.pose = self.body.measured_pose()

    def roughness_at(self, x, y):
        return float(self.site.at(self.site.roughness, x, y))

    def advance(self, dt):
        x, y, _ = self.body.pose
        self.body.step(*self.wheels, dt, roughness=self.roughness_at(x, y))
        self.time += dt
        self.pose = self.body.measured_pose()


def run(behavior, robot, task, progress=0.0, t_max=500.0, dt=DT):
    """The robot node's loop for one activation; returns the step results."""
    behavior.start(task, progress)
    results = []
    while robot.time < t_max:
        res = behavior.step(dt)
        results.append((robot.time, res))
        robot.progress[task.id] = max(robot.task_progress(task.id), res.progress)
        robot.advance(dt)
        if res.status is not Status.RUNNING:
            break
    behavior.stop()
    return results


@pytest.fixture(scope="module")
def mission():
    return load_mission(ROOT / "missions" / "quickstart.toml")


def make(cls, mission, robot_id="scout1", **kw):
    robot = LineRobot(mission, robot_id, **kw)
    b = cls()
    b.setup(robot)
    return b, robot


def test_stock_behaviours_are_registered_and_the_handle_fits_the_protocol(mission):
    names = {
        "path_planner": PathPlanner,
        "survey": Survey,
        "excavate": Excavate,
        "haul": Haul,
        "return_to_base": ReturnToBase,
    }
    assert names.keys() <= installed_behaviors().keys()
    for name, cls in names.items():
        assert load_behavior(name) is cls and cls.name == name
    robot = LineRobot(mission, "scout1")
    assert isinstance(robot, RobotHandle) and isinstance(robot.navigator, Navigation)


def test_path_planner_reaches_the_goal_with_monotone_progress(mission):
    b, robot = make(PathPlanner, mission)
    task = TaskSpec(id="go", behavior="path_planner", goal=(10.0, 3.0, 0.0))
    results = run(b, robot, task)
    progress = [r.progress for _, r in results]
    assert results[-1][1].status is Status.SUCCESS and progress[-1] == 1.0
    assert all(0.0 <= p <= 1.0 for p in progress)
    assert progress == sorted(progress) and max(progress[:-1]) < 1.0
    assert math.dist(robot.pose[:2], (10.0, 3.0)) < 0.1
    assert robot.wheels == (0.0, 0.0)  # stop() leaves it standing


def test_unreachable_goal_fails_with_an_event_and_gives_up_the_feedback(mission):
    b, robot = make(PathPlanner, mission, blocked=[(16.0, 16.0, 3.0)])
    task = TaskSpec(id="go", behavior="path_planner", goal=(16.0, 16.0, 0.0))
    assert b.applicable(task)
    results = run(b, robot, task)
    assert results[-1][1].status is Status.FAILURE
    assert robot.events[0][0] == "unreachable" and robot.events[0][1]["task"] == "go"
    assert not b.applicable(task)


def test_dependencies_gate_the_sensory_feedback(mission):
    b, robot = make(PathPlanner, mission)
    task = TaskSpec(id="go", behavior="path_planner", goal=(5.0, 5.0, 0.0), depends_on=["a"])
    assert not b.applicable(task)
    robot.progress["a"] = 1.0
    assert b.applicable(task)
    robot.progress["go"] = 1.0
    assert not b.applicable(task)


def test_survey_visits_every_point_in_order_and_a_takeover_skips_visited_ones(mission):
    points = [(8.0, 3.0), (8.0, 9.0), (2.0, 9.0)]
    task = TaskSpec(id="s", behavior="survey", params=SurveyParams(points=points))
    b, robot = make(Survey, mission)
    results = run(b, robot, task)
    assert results[-1][1].status is Status.SUCCESS
    visits = [
        min(range(len(robot.trail)), key=lambda i, p=p: math.dist(robot.trail[i][:2], p))
        for p in points
    ]
    assert visits == sorted(visits)
    assert all(math.dist(robot.trail[i][:2], p) < 0.1 for i, p in zip(visits, points, strict=True))
    # a teammate reported 2 of 3 points: go straight to the last one
    b2, robot2 = make(Survey, mission)
    results2 = run(b2, robot2, task, progress=2 / 3)
    assert results2[-1][1].status is Status.SUCCESS
    assert min(math.dist(q[:2], points[0]) for q in robot2.trail) > 1.0
    assert all(r.progress >= 2 / 3 for _, r in results2)


@pytest.mark.parametrize("roughness_share, factor", [(0.0, 1.0), (1.0, 2.0), (0.5, 1.5)])
def test_excavate_digs_work_seconds_slower_on_rough_ground(mission, roughness_share, factor):
    model = mission.model_of("scout1")
    b, robot = make(Excavate, mission, roughness=roughness_share * model.limits.max_roughness)
    task = replace(mission.tasks[1], site=(6.0, 3.0), depends_on=[])
    results = run(b, robot, task)
    assert results[-1][1].status is Status.SUCCESS
    digging = [t for t, r in results if r.progress > 0.0]
    assert math.dist(robot.pose[:2], (6.0, 3.0)) < 0.1
    assert digging[-1] - digging[0] + DT == pytest.approx(task.work * factor, abs=2 * DT)


def test_excavate_takeover_digs_only_what_is_left(mission):
    b, robot = make(Excavate, mission)
    task = replace(mission.tasks[1], site=(3.0, 3.0), depends_on=[])
    results = run(b, robot, task, progress=0.75)
    digging = [t for t, r in results if r.progress > 0.75]
    assert digging[-1] - digging[0] + DT == pytest.approx(0.25 * task.work, abs=2 * DT)


def test_haul_moves_only_what_was_dug_in_capacity_loads(mission):
    task = mission.tasks[2]  # haul-spoil: 20 units from dig-pit
    b, robot = make(Haul, mission, "hauler1")
    task = replace(task, site=(8.0, 27.0), params=replace(task.params, dump=(4.0, 24.0)))
    assert not b.applicable(task)  # nothing dug yet
    robot.progress["dig-pit"] = 0.5  # 10 units exist
    assert b.applicable(task)
    results = run(b, robot, task, t_max=200.0)
    assert results[-1][1].status is Status.RUNNING  # waiting at the site for more spoil
    assert robot.task_progress(task.id) == pytest.approx(0.5)
    assert not b.applicable(task)
    unloads = [f["progress"] for k, f in robot.events if k == "unloaded"]
    assert unloads == [pytest.approx(0.5)]  # one trip of capacity 10
    robot.progress["dig-pit"] = 1.0
    b2, robot2 = make(Haul, mission, "hauler1")
    robot2.progress = dict(robot.progress)
    results2 = run(b2, robot2, task, progress=robot.task_progress(task.id))
    assert results2[-1][1].status is Status.SUCCESS
    assert [f["progress"] for k, f in robot2.events if k == "unloaded"] == [pytest.approx(1.0)]


def test_return_to_base_goes_to_the_start_pose_without_a_goal(mission):
    b, robot = make(ReturnToBase, mission)
    robot.pose = (12.0, 12.0, 1.0)
    task = TaskSpec(id="home", behavior="return_to_base")
    assert run(b, robot, task)[-1][1].status is Status.SUCCESS
    assert math.dist(robot.pose[:2], mission.robot("scout1").start[:2]) < 0.1


# --- on the real navigator and body ---------------------------------------------------


@pytest.fixture(scope="module")
def quickstart():
    mission = load_mission(ROOT / "missions" / "quickstart.toml")
    model = mission.model_of("scout1")
    return mission, site_maps(
        mission, model, include_hidden=False, terrain=terrain_from_mission(mission)
    )


def _robot(quickstart, cls):
    mission, site = quickstart
    robot = BodyRobot(mission, "scout1", site)
    assert isinstance(robot, RobotHandle) and isinstance(robot.navigator, Navigation)
    behavior = cls()
    behavior.setup(robot)
    return behavior, robot


def test_path_planner_drives_the_body_to_the_goal_pose(quickstart):
    behavior, robot = _robot(quickstart, PathPlanner)
    task = TaskSpec(id="go", behavior="path_planner", goal=(10.0, 8.0, 1.0))
    results = run(behavior, robot, task, t_max=300.0, dt=PP_DT)
    assert results[-1][1].status is Status.SUCCESS
    x, y, th = robot.body.pose
    assert math.hypot(x - 10.0, y - 8.0) < 0.3
    assert abs(math.atan2(math.sin(th - 1.0), math.cos(th - 1.0))) < math.radians(10)
    progress = [r.progress for _, r in results]
    assert progress == sorted(progress)
    assert results[-1][0] >= robot.navigator.trajectory.t_end  # no arrival before the plan ends


def test_goal_in_the_minefield_is_unreachable_and_reported(quickstart):
    behavior, robot = _robot(quickstart, PathPlanner)
    task = TaskSpec(id="mines", behavior="path_planner", goal=(16.0, 16.0, 0.0))
    results = run(behavior, robot, task, t_max=300.0, dt=PP_DT)
    assert results[-1][1].status is Status.FAILURE and len(results) == 1
    kind, fields = robot.events[0]
    assert kind == "unreachable" and "16" in fields["reason"]
    assert not behavior.applicable(task)


def test_survey_and_excavate_on_the_real_site(quickstart):
    mission, site = quickstart
    survey, robot = _robot(quickstart, Survey)
    task = TaskSpec(
        id="s", behavior="survey", params=SurveyParams(points=[(8.0, 6.0), (12.0, 3.0)])
    )
    assert run(survey, robot, task, dt=PP_DT)[-1][1].status is Status.SUCCESS
    assert math.dist(robot.body.pose[:2], (12.0, 3.0)) < 0.3
    dig = Excavate()
    dig.setup(robot)
    task = replace(mission.tasks[1], site=(14.0, 5.0), depends_on=[], work=4.0)
    results = run(dig, robot, task, dt=PP_DT)
    assert results[-1][1].status is Status.SUCCESS
    digging = [t for t, r in results if r.progress > 0.0]
    rate = 1.0 / (1.0 + robot.roughness_at(14.0, 5.0) / robot.model.limits.max_roughness)
    assert digging[-1] - digging[0] + PP_DT == pytest.approx(4.0 / rate, abs=2 * PP_DT)
