"""A behaviour's faults explain themselves: a child gone before joining, idle robots refused."""

import importlib
import os
import re
import sys
import time

import pytest
from conftest import dwell_mission, plugin_env, spied_node, summary

from cams.config.mission import load_mission
from cams.config.schema import ValidationError
from cams.net.bus import Keys
from cams.net.messages import Clock, decode
from cams.net.record import read_meta, read_recording

FAULTY = '''
import time

from cams.behavior import Behavior, Status, StepResult


class BrokenSetup(Behavior):
    """Raises in setup: its robot's process ends before it joins."""

    name = "broken_setup"

    def setup(self, robot):
        raise RuntimeError("broken_setup: no tool attached")


class Raiser(Behavior):
    """Raises in its third step."""

    name = "raiser"

    def start(self, task, progress):
        super().start(task, progress)
        self.steps = 0

    def step(self, dt):
        self.steps += 1
        if self.steps == 3:
            raise ValueError(f"raiser: bad reading on {self.robot.id}")
        return StepResult(Status.RUNNING, 0.1)


class Looper(Behavior):
    """Its first step loops for 0.6 wall s (the mission's budget is 0.2 s), then it dwells."""

    name = "looper"
    looped = False
    told = []

    def step(self, dt):
        if not Looper.looped:
            Looper.looped = True
            until = time.monotonic() + 0.6
            while time.monotonic() < until:
                pass
        self.progress = min(1.0, self.progress + dt)
        return StepResult(Status.SUCCESS if self.progress >= 1.0 else Status.RUNNING, self.progress)

    def stop(self, reason):
        super().stop(reason)
        self.robot.emit("looper_stopped", reason=reason)


class Never(Behavior):
    """Its feedback is never true, and it says no more why (no check, no blocked)."""

    name = "never"

    def applicable(self, task):
        return False


class Recorder(Behavior):
    """Works forever; keeps each reason it is stopped with."""

    name = "recorder"
    reasons = []
    off = set()  # tasks whose feedback a test turned false

    def applicable(self, task):
        return task.id not in Recorder.off and super().applicable(task)

    def step(self, dt):
        self.robot.drive(0.0, 0.0)
        return StepResult(Status.RUNNING, 0.1)

    def stop(self, reason):
        Recorder.reasons.append((self.task.id, reason))
        super().stop(reason)


class OldStyle(Behavior):
    """A behaviour from before stop reasons: ``stop()`` takes none, and still works."""

    name = "old_style"

    def step(self, dt):
        self.progress = min(1.0, self.progress + dt)
        return StepResult(Status.SUCCESS if self.progress >= 1.0 else Status.RUNNING, self.progress)

    def stop(self):
        super().stop()
        self.robot.emit("old_style_stopped")
'''


@pytest.fixture(scope="module")
def faulty_env(tmp_path_factory, plugin_path):
    """Child environment with the dwell plug-in and the faulty behaviours."""
    root = tmp_path_factory.mktemp("faulty")
    entries = {
        name: f"cams_test_faulty:{cls}"
        for name, cls in [
            ("broken_setup", "BrokenSetup"),
            ("raiser", "Raiser"),
            ("looper", "Looper"),
            ("old_style", "OldStyle"),
            ("never", "Never"),
            ("recorder", "Recorder"),
        ]
    }
    return plugin_env(root, "cams_test_faulty", FAULTY, entries, plugin_path)


def _extra_task(path, behavior):
    """Add one task of ``behavior`` to a dwell mission, and that behaviour to robot r2."""
    text = path.read_text().replace(
        'id = "r2"\nmodel = "atrv-mini"\nstart = [2.0, 1.0, 0.0]\nbehaviors = ["dwell"]',
        f'id = "r2"\nmodel = "atrv-mini"\nstart = [2.0, 1.0, 0.0]\nbehaviors = ["{behavior}"]',
    )
    assert behavior in text
    path.write_text(text + f'\n[[tasks]]\nid = "odd"\nbehavior = "{behavior}"\n')
    return path


def test_a_child_gone_before_joining_ends_the_wait_at_once(tmp_path, launch, faulty_env):
    mission = _extra_task(dwell_mission(tmp_path), "broken_setup")
    out = tmp_path / "run"
    run = launch(mission, out, "--quiet", env=faulty_env)
    said, heard = "", None
    for line in run.proc.stdout:  # the launcher's lines as they come, to its end
        said += line
        if heard is None and "before joining" in line:
            heard = time.time()
    code = run.wait()
    assert code == 1 and heard is not None, said
    log = out / "logs" / "r2.log"
    exited = os.stat(log).st_mtime  # the child's last word: its traceback
    # the target is 2 s; the join timeout it replaces is 60 s
    assert heard - exited < 20.0, (heard - exited, run.output)
    assert "cams run: robot r2 exited with code 1 before joining; the last lines of its log" in said
    assert "RuntimeError: broken_setup: no tool attached" in said, said  # the log tail, shown
    assert "did not join" not in run.output
    if (out / "meta.json").is_file():  # control may not have begun its recording yet
        meta = read_meta(out)
        assert meta["reason"] == "robot r2 exited with code 1 before joining"
        assert "joined" not in meta and summary(out)["result"] == "failed"


def _idle_mission(tmp_path, spare):
    """Two robots: r2 lists only survey, and every task is a dwell."""
    extra = {"r2": "spare = true\n"} if spare else None
    head, r2 = (
        dwell_mission(tmp_path, work=(1.0,), robot_extra=extra).read_text().split('id = "r2"')
    )
    r2 = r2.replace('behaviors = ["dwell"]', 'behaviors = ["survey"]', 1)
    path = tmp_path / "dwell.toml"
    path.write_text(f'{head}id = "r2"{r2}')
    return path


def test_a_robot_with_nothing_to_do_is_refused_unless_a_spare(tmp_path, plugin_path):
    with pytest.raises(ValidationError) as err:
        load_mission(_idle_mission(tmp_path, spare=False))
    assert err.value.problems == [
        f"{tmp_path / 'dwell.toml'}: robots[1].behaviors: robot 'r2' can do none of the tasks "
        "(its behaviours: survey; the tasks': dwell): give it a task it can do, or write "
        "'spare = true' for an idle spare"
    ]
    (tmp_path / "spare").mkdir()
    assert load_mission(_idle_mission(tmp_path / "spare", spare=True)).robot("r2").spare
    (tmp_path / "open").mkdir()  # an open mission: robots may wait for work the operator adds
    path = _idle_mission(tmp_path / "open", spare=False)
    path.write_text(
        path.read_text().replace('clock = "lockstep"', 'clock = "lockstep"\nend = "open"')
    )
    assert not load_mission(path).robot("r2").spare


def test_a_spare_stands_by_while_the_team_works(tmp_path, launch, child_env):
    out = tmp_path / "run"
    run = launch(_idle_mission(tmp_path, spare=True), out, "--quiet", env=child_env)
    assert run.wait() == 0, run.output
    s = summary(out)
    assert [(t["id"], t["done_by"]) for t in s["tasks"]] == [("job0", "r1")]
    spare = next(r for r in s["robots"] if r["id"] == "r2")
    assert spare["alive"] and spare["distance"] == 0.0


def _faulty_mission(tmp_path):
    """r2 takes a task whose step raises; r1 one whose first step overruns, and an old one."""
    path = dwell_mission(tmp_path, time_limit=20.0)
    text = path.read_text().replace('clock = "lockstep"', 'clock = "lockstep"\nstep_budget = 0.2')
    r1, r2 = 'behaviors = ["dwell"]', 'behaviors = ["dwell"]'
    head, rest = text.split('id = "r2"')
    head = head.replace(r1, 'behaviors = ["dwell", "looper", "old_style"]')
    rest = rest.replace(r2, 'behaviors = ["dwell", "raiser"]', 1)
    tasks = "".join(
        f'[[tasks]]\nid = "{t}"\nbehavior = "{t}"\n' for t in ("raiser", "looper", "old_style")
    )
    path.write_text(f'{head}id = "r2"{rest}\n{tasks}')
    return path


def _events(out, kind):
    keys = Keys("dwell")
    found = []
    for rec in read_recording(out):
        if rec.payload is not None and keys.kind_of(rec.key)[0] == "event":
            ev = decode("event", rec.payload)
            if ev.event == kind:
                found.append(ev)
    return found


@pytest.mark.parametrize("hosted", [False, True], ids=["own-process", "hosted"])
def test_a_raising_and_an_overlong_step_are_told(tmp_path, launch, faulty_env, hosted):
    out = tmp_path / "run"
    args = ["--quiet", "--robots-per-process", "2" if hosted else "1"]
    run = launch(_faulty_mission(tmp_path), out, *args, env=faulty_env)
    code = run.wait()
    assert code == 1, run.output  # the raiser's task is never done: the time limit
    robots = {r["id"]: r for r in summary(out)["robots"]}
    assert all(r["alive"] for r in robots.values())  # the robot went on after the error
    (error,) = robots["r2"]["behavior_errors"]
    assert error["event"] == "behavior_error" and error["task"] == "raiser"
    assert (error["behavior"], error["call"], error["error"]) == ("raiser", "step", "ValueError")
    assert error["message"] == "raiser: bad reading on r2"
    assert error["frame"].endswith("cams_test_faulty.py:28 in step"), error
    (overrun,) = robots["r1"]["behavior_errors"]
    assert (overrun["event"], overrun["task"], overrun["budget"]) == ("step_overrun", "looper", 0.2)
    assert overrun["wall"] > 0.2 and "cams_test_faulty.py" in overrun["frame"], overrun
    assert overrun["frame"].endswith(" in step"), overrun
    # told on the console too, with the report
    assert "  behaviour faults:" in run.output
    assert (
        "r2 t=" in run.output
        and "raiser: ValueError: raiser: bad reading on r2 (in step)" in run.output
    )
    assert "looper: step over its 0.2 s budget" in run.output
    # stop told why; an old stop() without a reason still called
    assert [e.detail["reason"] for e in _events(out, "looper_stopped")] == ["done"]
    assert [e.robot for e in _events(out, "old_style_stopped")] == ["r1"]


def test_a_task_no_live_robot_can_start_ends_the_mission_naming_each_reason(
    tmp_path, launch, faulty_env
):
    path = dwell_mission(tmp_path, work=(1.0,), time_limit=300.0)
    text = path.read_text().replace(
        'clock = "lockstep"', 'clock = "lockstep"\nstranded_grace = 3.0'
    )
    text = text.replace('behaviors = ["dwell"]', 'behaviors = ["dwell", "never"]')
    path.write_text(text + '\n[[tasks]]\nid = "odd"\nbehavior = "never"\n')
    out = tmp_path / "run"
    run = launch(path, out, "--quiet", env=faulty_env)
    assert run.wait() == 1, run.output
    reason = read_meta(out)["reason"]
    said = re.fullmatch(
        r"stranded task odd \(never\): no live robot that may do it can start it, since "
        r"t=([0-9.]+) s and for 3 s \(r1: behaviour never is not applicable; "
        r"r2: behaviour never is not applicable\)",
        reason,
    )
    assert said, reason
    s = summary(out)
    assert s["sim_time"] < 60.0  # not the time limit: the grace after the last robot said so
    assert s["sim_time"] >= float(said[1]) + 3.0 - 1e-6
    assert [t["done"] for t in s["tasks"]] == [True, False]  # job0 was done first
    blocked = _events(out, "blocked")
    assert {(e.robot, e.task) for e in blocked} == {("r1", "odd"), ("r2", "odd")}


@pytest.fixture
def faulty_here(faulty_env):
    """The faulty plug-ins importable in this process too (the child env's first path)."""
    root = faulty_env["PYTHONPATH"].split(os.pathsep)[0]
    sys.path.insert(0, root)
    yield sys.modules.setdefault("cams_test_faulty", importlib.import_module("cams_test_faulty"))
    sys.path.remove(root)
    sys.modules.pop("cams_test_faulty", None)


def test_stop_is_told_canceled_preempted_and_shutdown(tmp_path, faulty_here):
    path = dwell_mission(tmp_path, robots=("r1",), work=())
    path.write_text(
        path.read_text().replace('behaviors = ["dwell"]', 'behaviors = ["recorder"]')
        + "".join(f'[[tasks]]\nid = "{t}"\nbehavior = "recorder"\n' for t in "abc")
    )
    reasons = faulty_here.Recorder.reasons
    reasons.clear()
    faulty_here.Recorder.off.clear()
    ticks = iter(range(1, 1000))

    def tick_until(robot, done):
        while not done():
            k = next(ticks)
            robot.tick(Clock(tick=k, t=round(k * 0.1, 9), dt=0.1, sent={}))

    with spied_node(load_mission(path), "r1") as (robot, _):
        tick_until(robot, lambda: robot.active is not None)
        first = robot.active
        robot.failed.add(first)  # what the operator's cancel does (cams.runtime.robot_orders)
        tick_until(robot, lambda: robot.active not in (None, first))
        assert reasons == [(first, "canceled")]
        second = robot.active
        faulty_here.Recorder.off.add(second)  # its feedback gone: ALLIANCE lets it go
        tick_until(robot, lambda: robot.active not in (None, first, second))
        assert reasons == [(first, "canceled"), (second, "preempted")]
        third = robot.active
        robot.lifecycle.shutdown()  # the robot ends
        assert reasons[2:] == [(third, "shutdown")] and robot.active is None
