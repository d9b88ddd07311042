"""The field clock, ``[mission] clock = "wall"`` (issue 13, part 3).

Each robot steps on its own monotonic clock; mission control only records, keeps
the ledger and writes the summary. The end-to-end tests run real processes over
real zenoh on 127.0.0.1.
"""

import re
import time

import pytest
from conftest import dwell_mission, our_processes, summary
from test_routers import fleet, routers_table

from cams.cli import EXIT_INVALID, main
from cams.config.mission import load_mission
from cams.net import messages
from cams.net.bus import Keys, free_endpoint
from cams.net.messages import Activity, Progress
from cams.net.record import read_recording
from cams.runtime.ledger import TaskLedger

FINISHED = re.compile(r"t=([0-9.]+) finished task (\S+)")


def activity(robot, t, task, done=None):
    return Activity(
        robot=robot,
        t=t,
        task=task,
        behavior="dwell",
        progress=0.0,
        motivation={},
        done=done or {},
    )


def recorded(out):
    """(kind, ident, message) of every decodable sample of a fleet run's recording."""
    keys = Keys("fleet")
    found = []
    for r in read_recording(out):
        kind, ident = keys.kind_of(r.key)
        if r.payload is not None and kind in messages.TYPES:
            found.append((kind, ident, messages.decode(kind, r.payload)))
    return found


def finishes(log):
    """(task, t) of every task a robot's log says it finished."""
    return [(task, float(t)) for t, task in FINISHED.findall(log)]


# ---------------------------------------------------------------- the catch-up rule
def test_catch_up_credits_only_the_finishers_own_finish(tmp_path, plugin_path):
    """A control that heard neither claim nor progress credits a finish from the finisher
    itself; a teammate's finish relayed or forged is never credited."""
    mission = load_mission(dwell_mission(tmp_path, work=(3.0, 3.0, 3.0), robots=("r1", "r2")))
    ledger = TaskLedger(mission)
    ledger.take(activity("r1", 0.0, "job0"))
    ledger.take(activity("r2", 0.0, "job1"))
    # r2 says it finished job0, which r1 holds: a forged teammate's finish
    why = ledger.take(activity("r2", 1.0, None, {"job0": ("r2", 0.9)}))
    assert why == "'r2' reports finishing task 'job0', which 'r1' holds"
    # r2 relays a finish in r1's name: not credited (only the finisher speaks for itself)
    assert ledger.take(activity("r2", 1.1, None, {"job0": ("r1", 0.9)})) is None
    assert not ledger.tasks["job0"].done
    # a stranger's finish, and one of a task not in the mission, count for nothing
    assert "not a robot" in ledger.take(activity("ghost9", 1.2, None, {"job2": ("ghost9", 1.0)}))
    assert ledger.take(activity("r2", 1.3, None, {"nojob": ("r2", 1.0)})) is None
    assert not any(e.done for e in ledger.tasks.values())
    # r2's own finish of its own task, and of job2 nobody holds (it claimed and finished it
    # while control was away): credited as of the finish time, not the broadcast's
    assert (
        ledger.take(activity("r2", 5.0, None, {"job1": ("r2", 2.5), "job2": ("r2", 4.5)})) is None
    )
    job1, job2 = ledger.tasks["job1"], ledger.tasks["job2"]
    assert (job1.done, job1.done_by, job1.finished) == (True, "r2", 2.5)
    assert (job2.done, job2.done_by, job2.finished) == (True, "r2", 4.5)
    # r1 finished job0 while away: its own broadcast credits it once, later ones change nothing
    ledger.take(activity("r1", 3.0, None, {"job0": ("r1", 2.9)}))
    ledger.take(activity("r1", 3.5, None, {"job0": ("r1", 2.9), "job1": ("r2", 2.5)}))
    assert (ledger.tasks["job0"].done_by, ledger.tasks["job0"].finished) == ("r1", 2.9)
    assert ledger.all_done()
    # the progress rule is unchanged: a teammate's completion is still refused
    fresh = TaskLedger(mission)
    fresh.take(activity("r1", 0.0, "job0"))
    fresh.take(activity("r2", 0.0, "job1"))
    forged = Progress(task="job0", t=0.5, robot="r2", progress=1.0, done=True)
    assert "does not hold" in fresh.take(forged)


# ---------------------------------------------------------------- bad input
@pytest.mark.parametrize("command", ["run", "control", "robot"])
def test_wall_clock_with_speed_max_is_refused_in_one_line(tmp_path, capsys, plugin_path, command):
    """The field clock needs a pace: --speed max is refused before anything starts."""
    mission = fleet(tmp_path, clock="wall")
    out = tmp_path / "run"
    args = {
        "run": [str(mission), "--out", str(out)],
        "control": ["--mission", str(mission), "--out", str(out)],
        "robot": ["--mission", str(mission), "--id", "r1"],
    }[command]
    code = main([command, *args, "--speed", "max"])
    assert code == EXIT_INVALID
    err = capsys.readouterr().err
    assert err == (
        f'cams {command}: --speed max: the mission\'s clock = "wall" paces each robot; '
        "give a finite --speed\n"
    )
    assert not out.exists()


def test_a_clock_that_is_neither_is_refused_saying_where(tmp_path, capsys, plugin_path):
    """A mission's speed is finite already (`speed = inf` is refused by the schema)."""
    mission = fleet(tmp_path, clock="sundial")
    assert main(["validate", str(mission)]) == EXIT_INVALID
    err = capsys.readouterr().err
    assert f"{mission}: mission.clock: expected one of lockstep, wall, found 'sundial'" in err
    assert "1 problem(s)" in err, err


# ---------------------------------------------------------------- end to end
@pytest.mark.slow
def test_wall_clock_mission_succeeds_undisturbed(tmp_path, launch, child_env):
    """`cams run` on the field clock: no clock on the bus, each robot's states on its own
    quanta, every task finished once, and the pace of the mission's speed."""
    mission = fleet(tmp_path, clock="wall", speed=20.0)
    out = tmp_path / "run"
    run = launch(mission, out, "--quiet", env=child_env)
    assert run.wait() == 0, run.output
    assert our_processes(str(mission)) == []
    s = summary(out)
    assert s["result"] == "succeeded" and all(t["done"] for t in s["tasks"]), s
    samples = recorded(out)
    assert not [m for kind, _, m in samples if kind == "clock"]  # control keeps no time
    for robot in ("r1", "r2"):
        states = [m for kind, ident, m in samples if kind == "state" and ident == robot]
        ticks = [m.tick for m in states]
        assert ticks == list(range(1, len(ticks) + 1))  # from control/start, none skipped
        assert all(abs(m.t - m.tick * 0.1) < 1e-9 for m in states)
    assert s["sim_time"] == pytest.approx(max(m.t for k, _, m in samples if k == "state"))
    logs = [finishes((out / "logs" / f"{r}.log").read_text()) for r in ("r1", "r2")]
    done = sorted(task for log in logs for task, _ in log)
    assert done == ["job0", "job1"]  # each finished exactly once
    by = {t["id"]: t["done_by"] for t in s["tasks"]}
    assert {task: r for r, log in zip(("r1", "r2"), logs, strict=True) for task, _ in log} == by


@pytest.mark.slow
def test_wall_clock_fault_strikes_on_the_robots_time_and_alliance_takes_over(
    tmp_path, launch, child_env
):
    """`cams run --kill` on the field clock strikes when the robots' states reach its time
    (there is no clock to wait for), and ALLIANCE on the robots' own time hands r2's task
    to r1."""
    mission = fleet(tmp_path, clock="wall", speed=10.0)
    out = tmp_path / "run"
    run = launch(mission, out, "--quiet", "--kill", "r2@1.0", env=child_env)
    assert run.wait() == 0, run.output
    struck = [line for line in run.output.splitlines() if "fault injected: SIGKILL to r2" in line]
    assert len(struck) == 1, run.output
    assert 1.0 <= float(struck[0].rsplit("t=", 1)[1].split()[0]) < 2.0
    s = summary(out)
    assert s["result"] == "succeeded"
    assert [(t["id"], t["done_by"]) for t in s["tasks"]] == [("job0", "r1"), ("job1", "r1")]
    assert [(r["id"], r["alive"]) for r in s["robots"]] == [("r1", True), ("r2", False)]


@pytest.mark.slow
@pytest.mark.parametrize("apart", [True, False], ids=["routers-apart", "control-routes"])
def test_wall_clock_control_killed_robots_finish_restarted_control_summarizes(
    tmp_path, processes, apart
):
    """The issue's test: SIGKILL mission control once a task is under way. The robots go
    on on their own clocks and finish every task; `cams control --resume` then catches up
    from their broadcasts and writes a summary with every task done, by a robot whose log
    says it finished it, at that time.

    Routers apart, the robots still hear each other: each task is finished exactly once.
    With control as the router nothing the robots say meanwhile reaches anyone: a robot
    that hears nobody holds (the lost link, test_field_link.py), so this mission lets them
    go on alone (a long lost_link_timeout); each takes its silent teammate for failed and
    does both tasks, and the restarted control hears no progress of a finish: it learns
    them from the finishes the activities report.
    """
    eps = [free_endpoint(), free_endpoint()]
    mission = fleet(
        tmp_path,
        work=(8.0, 4.0),
        speed=4.0,
        time_limit=300.0,
        clock="wall",
        extra=routers_table(eps) if apart else "",
    )
    if not apart:
        alone = 'clock = "wall"\nlost_link_timeout = 600.0'
        mission.write_text(mission.read_text().replace('clock = "wall"', alone))
    out = tmp_path / "run"
    routes, robots = processes.team(mission, out, eps, apart)
    processes.kill_under_way("control")
    assert not [m for k, _, m in recorded(out) if k == "progress" and m.done], "killed too late"

    def finished():
        return {r: finishes(processes.log(r)) for r in robots}

    def on_their_own():
        done = {task for log in finished().values() for task, _ in log}
        gone = all("mission control's token went away" in processes.log(r) for r in robots)
        return done == {"job0", "job1"} and gone

    started = time.monotonic()
    while not on_their_own():
        assert all(p.poll() is None for p in robots.values()), processes.log("r1")
        assert time.monotonic() - started < 300, finished()  # a hang guard, not a speed target
        time.sleep(0.2)  # the logs are the only window into the robots
    again = processes.start(
        "resumed", "control", "--mission", str(mission), "--resume", str(out), *routes
    )
    assert again.wait(300) == 0, processes.log("resumed")
    for r, proc in robots.items():
        assert proc.wait(120) == 0, processes.log(r)
    s = summary(out)
    assert s["result"] == "succeeded" and all(t["done"] for t in s["tasks"]), s
    logs = finished()
    for task in s["tasks"]:
        told = [(r, t) for r, log in logs.items() for tid, t in log if tid == task["id"]]
        by = [t for r, t in told if r == task["done_by"]]
        assert by and task["finished"] == pytest.approx(min(by), abs=0.01), (task, logs)
        assert len(told) == 1 or not apart, told  # exactly once while they heard each other
    samples = recorded(out)
    commands = [ident for kind, ident, _ in samples if kind == "control"]
    assert commands.count("start") == 1 and commands.count("resume") == 1, commands
    assert not [m for k, _, m in samples if k == "clock"]  # nobody but the robots keeps time
    assert any(k == "activity" and m.done for k, _, m in samples)
    if not apart:  # no finish came as progress: the activities' reports were all there was
        assert not [m for k, _, m in samples if k == "progress" and m.done]
