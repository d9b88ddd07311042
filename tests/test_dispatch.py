"""Tasks at run time (issue 29, item 2 and the open mission of item 1): ``cams task add``,
``forfeit``, ``priority``, ``list`` and ``cams mission end``, by hand and in one open
lockstep mission of real robot processes over real zenoh."""

import subprocess

import pytest
from conftest import CAMS, ROOT, summary
from test_operations import Watch

from cams.cli import EXIT_FAILED, EXIT_INVALID, EXIT_OK, main
from cams.config.dispatch import with_tasks
from cams.config.mission import load_mission
from cams.config.schema import ValidationError
from cams.net.messages import Control
from cams.team.alliance import Alliance
from cams.team.priority import RANGE, URGENCY

MISSION = """
[mission]
id = "ops"
seed = 5
time_limit = 3000.0
speed = 8.0
tick = 0.1
end = "open"

[terrain]
generator = "flat"
size = [64, 64]
resolution = 0.5

[alliance]
theta = 5.0
delta_slow = 0.2
delta_fast = 2.0
phi = 60.0
psi = 20.0
lambda = 400.0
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
goal = [30.0, 30.0, 0.0]
"""
ADDED = """
[[tasks]]
id = "a"
behavior = "path_planner"
goal = [4.0, 3.0, 0.0]

[[tasks]]
id = "b"
behavior = "path_planner"
goal = [4.0, 13.0, 0.0]
depends_on = ["far"]

[[tasks]]
id = "c"
behavior = "path_planner"
goal = [8.0, 8.0, 0.0]
priority = 2
not_before = {not_before}
"""
#: Bad additions and the refusal each gets (mission control's reply), nothing changed.
BAD = {
    'behavior = "path_planner"\ngoal = [4.0, 4.0, 0.0]\nid = "far"': (
        "control/add: tasks[0].id: duplicate task id 'far' (first at the mission's task 'far')"
    ),
    'id = "x"\nbehavior = "path_planner"\ngoal = [99.0, 4.0, 0.0]': (
        "control/add: tasks[0].goal: expected a point on the terrain (x in [0, 31.5], "
        "y in [0, 31.5]), found [99.0, 4.0, 0.0]"
    ),
    'id = "x"\nbehavior = "path_planner"\ngoal = [4.0, 4.0, 0.0]\ndepends_on = ["zz"]': (
        "control/add: tasks[0].depends_on[0]: unknown task id 'zz'"
    ),
    'id = "x"\nbehavior = "path_planner"\ngoal = [4.0, 4.0, 0.0]\nparams = { speed = 2 }': (
        "control/add: tasks[0].params.speed: unknown key"
    ),
    'id = "x"\nbehavior = "dig"\nsite = [4.0, 4.0]': "control/add: tasks[0].behavior: unknown",
}


@pytest.fixture
def ops(tmp_path):
    path = tmp_path / "ops.toml"
    path.write_text(MISSION)
    return path


def tasks_file(tmp_path, name, text):
    path = tmp_path / f"{name}.toml"
    path.write_text(text)
    return path


# ---------------------------------------------------------------- by hand
def test_added_tasks_are_validated_as_a_missions_and_named_as_the_files_own(ops):
    mission = load_mission(ops)
    merged, ids = with_tasks(mission, ADDED.format(not_before=50.0), "control/add")
    assert ids == ["a", "b", "c"] and [t.id for t in merged.tasks] == ["far", "a", "b", "c"]
    c = merged.tasks[-1]
    assert (c.priority, c.not_before, c.depends_on) == (2, 50.0, [])
    assert merged.tasks[2].depends_on == ["far"]
    for body, refusal in BAD.items():
        with pytest.raises(ValidationError) as exc:
            with_tasks(merged, f"[[tasks]]\n{body}\n", "control/add")
        assert exc.value.problems[0].startswith(refusal), exc.value.problems
    for text, refusal in (
        ("[[tasks]\n", "control/add: not valid TOML"),
        ("robots = 1\n", "control/add: robots: unknown key (expected only [[tasks]] tables)"),
    ):
        with pytest.raises(ValidationError) as exc:
            with_tasks(merged, text, "control/add")
        assert exc.value.problems[0].startswith(refusal)


def test_a_high_priority_set_is_taken_up_sooner_and_first(ops):
    """Each step of priority doubles the fast impatience (theta reached in half the time);
    of two sets ready at once, the higher priority wins though it is no further up."""
    mission, _ = with_tasks(load_mission(ops), ADDED.format(not_before=0.0), "control/add")
    engine = Alliance.from_mission(mission, "r1")
    assert engine.priority == {"far": 0, "a": 0, "b": 0, "c": 2}
    ready = dict.fromkeys(engine.sets, True)
    engine.update(0.0, ready)
    engine.update(0.1, ready)
    m = engine.motivation
    assert m["a"] == pytest.approx(0.2) and m["c"] == pytest.approx(URGENCY**2 * 0.2)
    assert engine.update(0.6, ready) is None  # c at 4.8 < theta 5
    assert engine.update(0.7, ready) == "c"  # a at 1.4: it would take 2.5 s
    for first, second in (("a", "c"), ("c", "a")):  # same speed (beyond RANGE): the top wins
        even = Alliance.from_mission(mission, "r1")
        even.priority.update({first: RANGE + 2, second: RANGE + 1})
        assert even.update(0.0, ready) is None
        assert even.update(0.1, ready) == first  # both at 51.2: far over theta, alike


# ---------------------------------------------------------------- end to end
def operator(*args, endpoint, code=EXIT_OK):
    got = main([*args, "--connect", endpoint, "--join-timeout", "60"])
    assert got == code, args


@pytest.mark.slow
def test_tasks_added_forfeited_reprioritised_in_an_open_mission(tmp_path, ops, launch, capsys):
    """An open mission of one task: r1 or r2 takes ``far``; ``cams task forfeit far``: the
    holder lets it go and its teammate takes it over, resuming its progress. Three tasks
    added (``c`` not before t = 150 s): all completed, ``c`` not started before then. Bad
    additions, unknown tasks, a forfeit of a task nobody holds, a non-operator's command
    and a replayed one are refused and change nothing; ``cams mission end``: succeeded."""
    out = tmp_path / "run"
    run = launch(ops, out, "--quiet")
    ep = run.endpoint
    w = Watch(ep)
    mission = ["--mission", str(ops)]
    try:

        def on_far(r):  # ticks r has held far (both may claim it at once: one yields)
            return sum(s.task == "far" for s in w.states[r])

        w.until(lambda: max(on_far(r) for r in ("r1", "r2")) >= 40, "4 s on far")
        holder = max(("r1", "r2"), key=on_far)
        other = "r2" if holder == "r1" else "r1"
        assert w.states[holder][-1].task == "far"
        operator("task", "forfeit", "far", *mission, endpoint=ep)
        w.until(lambda: w.event(other, "takeover"), "the teammate takes far over")
        takeover = w.event(other, "takeover")
        assert takeover.task == "far" and w.event(holder, "forfeited").task == "far"
        resumed = float(takeover.detail["detail"].removeprefix("resuming at "))
        assert resumed > 0.05, takeover  # from the progress the holder made
        assert not any(s.task == "far" for s in w.after(holder, w.event(holder, "forfeited").t))

        capsys.readouterr()
        for i, body in enumerate(BAD):  # each refused with its reason, nothing added
            bad = tasks_file(tmp_path, f"bad{i}", f"[[tasks]]\n{body}\n")
            operator("task", "add", "--file", str(bad), *mission, endpoint=ep, code=EXIT_INVALID)
            assert capsys.readouterr().err.startswith(f"cams task add: refused: {BAD[body]}")
        for args, refusal in (
            (["cancel", "nine"], "control/cancel: task 'nine' is not in the mission"),
            (["priority", "nine", "3"], "control/priority: task 'nine' is not in the mission"),
        ):
            operator("task", *args, *mission, endpoint=ep, code=EXIT_INVALID)
            assert capsys.readouterr().err == f"cams task {args[0]}: refused: {refusal}\n"

        added = tasks_file(tmp_path, "added", ADDED.format(not_before=150.0))
        operator("task", "add", "--file", str(added), *mission, endpoint=ep)
        operator("task", "add", "--file", str(added), *mission, endpoint=ep, code=EXIT_INVALID)
        assert "duplicate task id 'a'" in capsys.readouterr().err
        operator("task", "forfeit", "c", *mission, endpoint=ep, code=EXIT_INVALID)
        assert "expected a task under way, found queued" in capsys.readouterr().err
        operator("task", "priority", "b", "5", *mission, endpoint=ep)
        capsys.readouterr()
        operator("task", "list", *mission, endpoint=ep)
        listed = capsys.readouterr().out
        rows = {line.split()[0]: line.split()[1:3] for line in listed.splitlines()[2:]}
        at = float(listed.split()[0].removeprefix("t="))
        assert {t: p for t, (_, p) in rows.items()} == {"far": "0", "a": "0", "b": "5", "c": "2"}
        assert rows["far"][0] in ("underway", "completed")
        assert rows["b"][0] == "queued" or rows["far"][0] == "completed"  # after far
        assert rows["c"][0] == "queued" or at >= 150.0  # not before 150 s
        forged = Control(sender="r1", t=0.0, reason="", task="far", ref="forged1")
        w.bus.put(w.bus.keys.control("forfeit"), forged)  # not the operator's: dropped
        told = Control(sender="operator", t=0.0, reason="", task="a", priority=1, ref="once")
        for _ in range(2):  # the same command twice: the second is a replay
            w.bus.put(w.bus.keys.control("priority"), told)
        w.until(lambda: all(w.event(r, "finished") for r in ("r1", "r2")), "first finishes")
        done = {"far", "a", "b", "c"}
        w.until(
            lambda: (
                {e.task for r in ("r1", "r2") for e in w.events[r] if e.event == "finished"} >= done
            ),
            "every task finished",
            limit=400.0,
        )
        operator("mission", "end", *mission, "--reason", "shift over", endpoint=ep)
        assert run.wait() == 0, run.output
    finally:
        w.bus.close()
    s = summary(out)
    assert s["result"] == "succeeded"
    tasks = {t["id"]: t for t in s["tasks"]}
    assert {t: tasks[t]["state"] for t in tasks} == dict.fromkeys(done, "completed")
    assert tasks["c"]["started"] >= 150.0 - 1e-6  # not_before
    assert tasks["far"]["holders"] == [holder, other]
    # refused: 5 bad adds, the duplicate add, a forfeit of a queued task, the replay, the
    # forged forfeit (sender check); unknown tasks are nonsense (dropped_malformed)
    assert s["messages"]["dropped_unauthorized"] >= 9
    assert main(["mission", "end", *mission, "--connect", ep, "--join-timeout", "1"]) == (
        EXIT_FAILED
    )  # nobody there any more


@pytest.mark.slow
def test_a_restarted_robot_follows_what_control_told_while_it_was_away(tmp_path, ops, launch):
    """r2 is killed; meanwhile a task is added, a zone closed and r2 decommissioned. A new
    r2 process, admitted, follows all three from its admission (``Admit.told``), in order,
    and claims nothing until recommissioned."""
    out = tmp_path / "run"
    run = launch(ops, out, "--quiet", "--kill", "r2@3")
    while "SIGKILL to r2" not in (line := run.proc.stdout.readline()):
        assert line, run.output
        run.output += line
    ep = run.endpoint
    mission = ["--mission", str(ops)]
    late = tasks_file(tmp_path, "late", '[[tasks]]\nid = "late"\nbehavior = "path_planner"\n'
                      'goal = [3.0, 28.0, 0.0]\n')  # fmt: skip
    operator("task", "add", "--file", str(late), *mission, endpoint=ep)
    operator("zone", "close", "pit", "--polygon", "20,2", "24,2", "24,6", *mission, endpoint=ep)
    operator("fleet", "decommission", "r2", *mission, endpoint=ep)
    w = Watch(ep)
    again = subprocess.Popen(
        [*CAMS, "robot", "--mission", str(ops), "--id", "r2", "--connect", ep],
        cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
    )  # fmt: skip
    try:
        w.until(lambda: w.event("r2", "decommissioned"), "the new r2 follows what it missed")
        kinds = [e.event for e in w.events["r2"]]
        assert (
            kinds.index("tasks_added") < kinds.index("zone_closed") < kinds.index("decommissioned")
        )
        out_at = w.event("r2", "decommissioned").t
        w.until(lambda: len(w.after("r2", out_at)) >= 30, "3 s out of service")
        assert not any(s.task for s in w.after("r2", out_at))
        operator("fleet", "recommission", "r2", *mission, endpoint=ep)
        w.until(lambda: w.event("r2", "recommissioned"), "r2 back in service")
        operator("mission", "end", *mission, endpoint=ep)
        assert run.wait() == 0, run.output
        again.communicate(timeout=120)
    finally:
        w.bus.close()
        if again.poll() is None:
            again.kill()
            again.wait()
    assert again.returncode == 0
