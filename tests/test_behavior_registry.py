"""The behaviour registry: shipped missions validate, and a real third-party plug-in installs."""

import sys
from pathlib import Path

import pytest

from cams.behavior import Behavior, Status, UnknownBehavior, installed_behaviors, load_behavior
from cams.config.mission import load_mission
from cams.config.schema import ValidationError

ROOT = Path(__file__).resolve().parents[1]
PLUGIN = Path(__file__).resolve().parent / "plugin"
MISSION = PLUGIN / "missions" / "beacon.toml"


def test_a_task_missing_what_its_behaviour_requires_is_reported(tmp_path):
    text = (ROOT / "missions" / "quickstart.toml").read_text()
    bad = tmp_path / "missions" / "bad.toml"
    bad.parent.mkdir()
    dump = next(line for line in text.splitlines(keepends=True) if line.startswith("dump ="))
    site = next(line for line in text.splitlines(keepends=True) if line.startswith("site ="))
    bad.write_text(text.replace(dump, "").replace(site, ""))
    with pytest.raises(ValidationError) as err:
        load_mission(bad)
    problems = err.value.problems
    assert [p for p in problems if ": tasks[1].site: " in p and "'excavate' needs 'site'" in p]
    assert [p for p in problems if ": tasks[2].params.dump: missing required key" in p], problems


# before the module-scoped beacon_plugin fixture installs it
def test_without_the_plugin_the_mission_fails_listing_installed_behaviours():
    if "deploy_beacon" in installed_behaviors():
        pytest.skip("cams-beacon is installed in this environment")
    with pytest.raises(ValidationError) as err:
        load_mission(MISSION)
    problems = [p for p in err.value.problems if "unknown behaviour 'deploy_beacon'" in p]
    assert problems, err.value.problems
    listed = problems[0].split("(installed: ")[1].rstrip(")").split(", ")
    assert listed == sorted(listed)  # other tests' plug-ins (dwell) may be installed too
    assert {"excavate", "haul", "path_planner", "return_to_base", "survey"} <= set(listed)
    with pytest.raises(UnknownBehavior, match="deploy_beacon"):
        load_behavior("deploy_beacon")


class _Standing:
    """Just enough of a RobotHandle for a behaviour that never moves."""

    def __init__(self, mission, robot_id):
        self.mission, self.id = mission, robot_id
        self.wheels = None
        self.events = []

    def drive(self, wheel_left, wheel_right):
        self.wheels = (wheel_left, wheel_right)

    def task_progress(self, task_id):
        return 0.0

    def emit(self, kind, **fields):
        self.events.append((kind, fields))


def test_third_party_plugin_registers_validates_and_runs(beacon_plugin):
    assert "deploy_beacon" in installed_behaviors()
    mission = load_mission(MISSION)
    cls = load_behavior("deploy_beacon")
    assert issubclass(cls, Behavior) and cls.__module__ == "cams_beacon"
    assert Path(sys.modules["cams_beacon"].__file__).resolve().parent != PLUGIN / "cams_beacon"
    behavior = cls()
    robot = _Standing(mission, "scout1")
    behavior.setup(robot)
    task = mission.tasks[0]
    assert behavior.applicable(task)
    behavior.start(task, 0.0)
    results = [behavior.step(0.5) for _ in range(6)]
    assert [r.status for r in results] == [Status.RUNNING] * 5 + [Status.SUCCESS]
    assert results[2].progress == pytest.approx(0.5) and robot.wheels == (0.0, 0.0)
    (kind, fields), *_ = robot.events
    assert kind == "beacon_deployed" and fields["params"] == "BeaconParams"
    assert (fields["channel"], fields["label"], fields["range"]) == (7, "beacon", 40.0 * 0.25)
