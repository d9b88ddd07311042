"""Live operations (issue 29): the all-stop (``cams stop``, ``cams release``) and a task's
cancel (``cams task cancel``), by hand and in one lockstep mission of real processes."""

import time

import pytest
from conftest import summary

from cams.cli import EXIT_INVALID, EXIT_OK, main
from cams.config.mission import load_mission
from cams.net.bus import Bus, BusConfig, Inbound, Keys
from cams.net.messages import Control
from cams.net.senders import SenderCheck
from cams.runtime.ledger import TaskLedger
from cams.runtime.link import Link

MISSION = """
[mission]
id = "ops"
seed = 3
time_limit = 2000.0
speed = {speed}
tick = 0.1

[terrain]
generator = "flat"
size = [32, 32]
resolution = 0.5

[alliance]
theta = 5.0
delta_slow = 0.2
delta_fast = 2.0
phi = 60.0
psi = 20.0
lambda = 200.0
rho = 2.0
tau = 3.0

[[robots]]
id = "r1"
model = "atrv-mini"
start = [1.0, 2.0, 0.0]
behaviors = ["path_planner"]

[[robots]]
id = "r2"
model = "atrv-mini"
start = [1.0, 14.0, 0.0]
behaviors = ["path_planner"]

[[tasks]]
id = "far"
behavior = "path_planner"
goal = [15.0, 8.0, 0.0]

[[tasks]]
id = "near"
behavior = "path_planner"
goal = [6.0, 8.0, 0.0]

[[tasks]]
id = "after"
behavior = "path_planner"
goal = [3.0, 8.0, 0.0]
depends_on = ["far"]
"""
ROBOTS = ("r1", "r2")


@pytest.fixture
def ops(tmp_path):
    path = tmp_path / "ops.toml"
    path.write_text(MISSION.format(speed=2.0))
    return path


def control(cmd, sender="operator", robot=None, task=None):
    msg = Control(sender=sender, t=1.0, reason="", robot=robot, task=task)
    return Inbound(f"cams/ops/control/{cmd}", "control", cmd, msg, 0.0)


# ---------------------------------------------------------------- by hand
def test_a_stop_holds_until_the_operator_releases_it(ops):
    said = []
    link = Link("r1", load_mission(ops).file.mission, lambda kind, **d: said.append((kind, d)))
    link.hear(control("stop", robot="r2"))  # another robot's
    link.hear(control("stop", sender="r2"))  # not the operator's
    assert not link.holds() and said == []
    link.hear(control("stop"))  # every robot
    assert link.holds() and link.stopped
    assert said == [("stopped", {"task": None, "by": "operator", "reason": ""})]
    link.hear(control("release", robot="r1"))
    assert not link.holds() and said[1] == ("released", {"task": None, "by": "operator"})


def test_only_the_operator_may_stop_or_cancel():
    check = SenderCheck(ROBOTS)
    for cmd in ("stop", "cancel"):
        key = f"cams/ops/control/{cmd}"
        forged = Control(sender="r1", t=0.0, reason="", task="far")
        assert "not from the operator" in check.refusal(key, "control", cmd, forged)
        told = Control(sender="operator", t=0.0, reason="", task="far")
        assert check.refusal(key, "control", cmd, told) is None


def test_a_cancel_ends_the_task_fails_its_dependents_and_settles_the_mission(ops):
    ledger = TaskLedger(load_mission(ops))
    assert [ledger.state(t) for t in ("far", "near", "after")] == ["ready", "ready", "queued"]
    assert ledger.cancel("nine", "") == (
        "control/cancel: task: expected a task of the mission, found 'nine'"
    )
    assert ledger.cancel("far", "dump full") is None
    assert ledger.cancel("far", "") == "control/cancel: task 'far' is canceled already"
    assert not ledger.settled()  # near still to do
    tasks = {t["id"]: t for t in ledger.summary()}
    assert (tasks["far"]["state"], tasks["far"]["reason"]) == ("canceled", "dump full")
    assert (tasks["after"]["state"], tasks["after"]["reason"]) == (
        "failed",
        "depends on far, canceled",
    )
    assert tasks["near"]["state"] == "ready" and tasks["near"]["reason"] == ""
    ledger.tasks["near"].done = True
    assert ledger.settled() and ledger.state("near") == "completed"
    assert ledger.ends() == (
        False,
        "every task ended: 1 completed, 1 canceled, 1 failed; after (depends on far, canceled)",
    )


def test_the_cli_refuses_an_unknown_robot_before_sending(ops, capsys):
    """An unknown robot is refused here; an unknown task by mission control (tasks may have
    been added at run time: tests/test_dispatch.py)."""
    assert main(["stop", "r9", "--mission", str(ops)]) == EXIT_INVALID
    assert "cams stop: mission ops has no robot 'r9'" in capsys.readouterr().err
    for args in (["stop"], ["task"], ["task", "cancel"]):
        with pytest.raises(SystemExit) as exc:
            main([*args, "--mission", str(ops)])
        assert exc.value.code == EXIT_INVALID


# ---------------------------------------------------------------- end to end
class Watch:
    """The test's own session on the mission's bus: every robot's states and events."""

    def __init__(self, endpoint):
        self.bus = Bus(Keys("ops"), BusConfig(mode="client", connect=(endpoint,)))
        for key in (self.bus.keys.state(), self.bus.keys.event()):
            self.bus.subscribe(key)
        self.states = {r: [] for r in ROBOTS}
        self.events = {r: [] for r in ROBOTS}

    def until(self, done, what, limit=120.0):
        """Take in what comes until ``done()``; a hang guard, not a speed target."""
        deadline = time.monotonic() + limit
        while not done():
            assert time.monotonic() < deadline, f"not within {limit:g} s: {what}"
            got = self.bus.poll(0.5)
            if got is not None and got.kind in ("state", "event"):
                (self.states if got.kind == "state" else self.events)[got.ident].append(got.message)

    def event(self, robot, kind):
        return next((e for e in self.events[robot] if e.event == kind), None)

    def after(self, robot, t):
        """The states of ``robot`` stepped after mission time ``t``."""
        return [s for s in self.states[robot] if s.t > t + 1e-9]

    def moving(self, robot):
        return bool(self.states[robot]) and self.states[robot][-1].v > 0.1


def operator(*args, endpoint):
    assert main([*args, "--connect", endpoint, "--join-timeout", "60"]) == EXIT_OK


@pytest.mark.slow
def test_stop_all_release_and_cancel_in_the_lockstep(tmp_path, ops, launch, capsys):
    """Both robots drive to their tasks; ``cams stop --all``: each at zero velocity from its
    first tick after the stop, standing, until ``cams release --all``: both drive on. Then
    ``cams task cancel far``: accepted (a second is refused), its holder is at zero
    velocity from the next tick, nobody takes it up, ``after`` (which depends on it)
    fails, and the mission ends once ``near`` is done, long before its time limit."""
    out = tmp_path / "run"
    run = launch(ops, out, "--quiet")
    ep = run.endpoint
    w = Watch(ep)
    try:
        w.until(lambda: all(w.moving(r) for r in ROBOTS), "both robots under way")
        operator("stop", "--all", "--mission", str(ops), "--reason", "people", endpoint=ep)
        w.until(lambda: all(w.event(r, "stopped") for r in ROBOTS), "both stopped")
        stops = {r: w.event(r, "stopped").t for r in ROBOTS}
        w.until(lambda: all(len(w.after(r, stops[r])) >= 10 for r in ROBOTS), "ticks stopped")
        for r in ROBOTS:  # the lockstep goes on: each acknowledges its ticks, standing
            standing = w.after(r, stops[r])
            assert all(s.v == 0.0 and s.wheels == [0.0, 0.0] for s in standing), standing[:3]
            assert standing[0].t == pytest.approx(stops[r] + 0.1)  # within one tick
            assert {tuple(s.pose) for s in standing} == {tuple(standing[0].pose)}
        operator("release", "--all", "--run", str(out), endpoint=ep)
        w.until(lambda: all(w.moving(r) for r in ROBOTS), "both under way again")

        w.until(lambda: any(s.task == "far" for r in ROBOTS for s in w.states[r][-1:]), "far")
        holder = next(r for r in ROBOTS if w.states[r][-1].task == "far")
        operator("task", "cancel", "far", "--mission", str(ops), endpoint=ep)  # accepted
        again = ["task", "cancel", "far", "--mission", str(ops), "--connect", ep]
        assert main(again) == EXIT_INVALID  # mission control's reply: refused, nothing changed
        assert capsys.readouterr().err == (
            "cams task cancel: refused: control/cancel: task 'far' is canceled already\n"
        )
        w.until(lambda: w.event(holder, "canceled"), "the holder hears the cancel")
        canceled = w.event(holder, "canceled")
        assert canceled.task == "far" and canceled.detail["holding"] is True
        w.until(lambda: w.after(holder, canceled.t), "a tick after the cancel")
        assert run.wait() == 1, run.output  # failed: a task failed for the cancel
    finally:
        w.bus.close()
    first = w.after(holder, canceled.t)[0]
    assert first.t == pytest.approx(canceled.t + 0.1) and first.v == 0.0 and first.task is None
    assert not any(s.task == "far" for r in ROBOTS for s in w.after(r, canceled.t))
    s = summary(out)
    tasks = {t["id"]: t for t in s["tasks"]}
    assert {t: tasks[t]["state"] for t in tasks} == {
        "far": "canceled",
        "near": "completed",
        "after": "failed",
    }
    assert tasks["after"]["reason"] == "depends on far, canceled"
    assert s["result"] == "failed" and s["sim_time"] < 500.0  # not its time limit, 2000 s
