"""The robot node in-process, ticked by hand: PP on the body, hidden obstacle, replan."""

import math

import pytest
from conftest import ROOT, spied_node, tick_until

from cams.config.mission import load_mission
from cams.net.bus import Inbound
from cams.net.messages import Activity, Event, Obstacles, Plan, State

KEY = "cams/quickstart/robot/scout2/activity"

MISSION = """
[mission]
id = "detour"
seed = 5
time_limit = 200.0
tick = 0.1

[terrain]
generator = "flat"
size = [40, 48]
resolution = 0.5

[[hidden_obstacles]]
id = "rock"
shape = "circle"
center = [12.0, 10.0]
radius = 1.5

[[robots]]
id = "r1"
model = "atrv-mini"
start = [2.0, 10.0, 0.0]
behaviors = ["path_planner"]

[[tasks]]
id = "cross"
behavior = "path_planner"
goal = [21.0, 10.0, 0.0]
"""


@pytest.fixture
def node(tmp_path):
    path = tmp_path / "detour.toml"
    path.write_text(MISSION)
    with spied_node(load_mission(path), "r1") as (robot, sent):
        yield robot, sent


def test_hidden_obstacle_is_replanned_on_the_move_and_gone_around(node):
    robot, sent = node
    tick = tick_until(robot, lambda: "cross" in robot.done, 2000)
    assert "cross" in robot.done, "the robot never reached its goal"
    kinds = [m.event for m in sent if isinstance(m, Event)]
    assert kinds.index("obstacle_seen") < kinds.index("replanned") < kinds.index("arrived")
    replans = [m for m in sent if isinstance(m, Event) and m.event == "replanned"]
    assert replans[0].detail["on_the_move"] and "stop_inserted" not in kinds  # seen from afar
    assert robot.replans == len(replans) >= 1
    assert any(isinstance(m, Obstacles) and m.cells for m in sent)  # shared with the team
    assert sum(isinstance(m, Plan) for m in sent) >= 2  # first plan, revised plan
    states = [m for m in sent if isinstance(m, State)]
    assert [s.tick for s in states] == list(range(1, tick + 1))  # one state per tick
    assert min(s.clearance for s in states) > 0.0  # never inside the rock (true map)
    x, y, _ = robot.driver.where()
    assert math.hypot(x - 21.0, y - 10.0) < 0.3
    # the detour is longer than the straight 19 m line
    assert states[-1].distance > 19.0


def test_a_dropped_task_leaves_no_reference_to_replan(node):
    """A behaviour given up (acquiescence, a takeover) stops PP's reference with the robot.

    Else the reference drives on without the robot, and teammates' cells on its
    way bring replans and stop segments the robot never drives.
    """
    robot, sent = node
    tick_until(robot, lambda: robot.driver.where()[0] >= 4.0, 1000)  # under way, rock unseen
    assert robot.active == "cross" and robot.navigator.trajectory.t_end > 10.0
    robot.behaviors["cross"].stop()
    ref = robot.navigator.trajectory
    assert ref.t_end < robot.time + 5.0 and ref.sample(ref.t_end)[3] == 0.0
    result = robot.navigator.update_map(robot.truth, ref.t_end)  # a teammate shares the rock
    assert result.cells > 0
    assert not result.stopped and not result.on_the_move and result.events() == []


def test_a_teammates_claim_is_estimated_from_the_pose_its_activity_carries():
    """Robots do not follow each other's states: a claim's estimate starts from the pose
    in the activity that made it, and a robot's own activity carries where it decided."""
    mission = load_mission(ROOT / "missions" / "quickstart.toml")
    with spied_node(mission, "scout1") as (robot, sent):
        tick_until(robot, lambda: any(isinstance(m, Activity) for m in sent), limit=20)
        mine = next(m for m in sent if isinstance(m, Activity))
        assert mine.pose == pytest.approx(list(mission.robot("scout1").start))  # not moved yet
        task = next(t for t in mission.tasks if t.behavior == "survey")
        model = mission.model_of("scout2")
        for t, pose in ((5.0, [3.0, 6.0, 0.0]), (6.0, [15.0, 28.0, 1.0])):
            claim = Activity(
                robot="scout2",
                t=t,
                task=task.id,
                behavior="survey",
                progress=0.0,
                motivation={},
                pose=pose,
            )
            robot._take_in(Inbound(KEY, "activity", "scout2", claim, 0.0))  # as at its tick
            expected = robot.behaviors[task.id].estimate(robot.tasks[task.id], tuple(pose), model)
            assert robot.estimates.estimate("scout2", task.id, t) == pytest.approx(expected)
        first, second = (robot.estimates.estimate("scout2", task.id, t) for t in (5.0, 6.0))
        assert first != pytest.approx(second, abs=1.0)  # the pose is what it depends on
