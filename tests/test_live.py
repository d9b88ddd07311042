"""The live progress view: log lines of a real run, terminal redraws, control's views."""

import io
import json
import os
import time

import pytest
from conftest import ROOT, dwell_mission

from cams.config.mission import load_mission
from cams.net.bus import Bus, BusConfig, Inbound, Keys, free_endpoint
from cams.net.messages import Control, RobotView, TaskView, View
from cams.net.record import read_recording
from cams.runtime.live import LiveView


def known(t, robots, tasks=None):
    """A view of control at ``t``: robot → (speed, task) at ``t``, task → (progress, holder)."""
    return View(
        t=t,
        robots={r: RobotView(task=task, v=v, t=t) for r, (v, task) in robots.items()},
        tasks={
            k: TaskView(progress=p, holder=h, done=p == 1.0) for k, (p, h) in (tasks or {}).items()
        },
    )


def inbound(kind, message=None, ident=None, alive=None):
    return Inbound(
        key=f"cams/dwell/{kind}",
        kind=kind,
        ident=ident,
        message=message,
        received=time.time(),
        alive=alive,
    )


class FakeClock:
    def __init__(self):
        self.now = 100.0

    def __call__(self):
        return self.now


@pytest.mark.slow
def test_log_lines_of_a_real_run_name_every_robot_and_task(recorded_run):
    _, printed = recorded_run
    blocks = printed.split("live: ")[1:]
    assert len(blocks) >= 2  # the first draw and the final one at least
    for block in (blocks[0], blocks[-1]):
        lines = block.splitlines()
        assert lines[0].startswith("short: t =")
        for robot in ("r1", "r2"):
            assert any(line.split()[:2] == ["robot", robot] for line in lines), robot
        for task in ("north", "east", "corner"):
            assert any(line.split()[:2] == ["task", task] for line in lines), task
    final = blocks[-1].splitlines()
    assert "ended:" in final[0] and "x real time" in final[0]
    run_dir, _ = recorded_run
    summary = json.loads((run_dir / "summary.json").read_text())
    for task in summary["tasks"]:  # the final view is control's ledger at the end
        line = next(line for line in final if line.split()[:2] == ["task", task["id"]])
        assert ("done" in line.split()) == task["done"], line
    assert any(t["done"] for t in summary["tasks"])
    # control's views go to other sessions only: its recording holds none
    assert not any(r.key.endswith("/view") for r in read_recording(run_dir))
    r2 = next(line for line in final if line.split()[:2] == ["robot", "r2"])
    assert "DEAD" in r2  # killed at 12 s, while r1 worked to the end
    r1 = next(line for line in final if line.split()[:2] == ["robot", "r1"])
    assert "ended" in r1.split()


def test_terminal_view_redraws_in_place_and_is_throttled(tmp_path, plugin_path):
    mission = load_mission(dwell_mission(tmp_path))
    out, clock = io.StringIO(), FakeClock()
    view = LiveView(mission, out, tty=True, clock=clock)
    assert view.period == 0.25
    view.feed(inbound("alive", ident="r1", alive=True))
    view.feed(inbound("view", known(2.0, {"r1": (0.42, "job0")}, {"job0": (0.4, "r1")})))
    assert view.refresh()
    first = out.getvalue()
    height = 1 + len(mission.robots) + len(mission.tasks)
    assert first.count("\n") == height and not first.startswith("\x1b[")
    assert "robot r1" in first and "alive" in first and "dwell/job0" in first
    assert "0.42 m/s" in first and "40%" in first and "held by r1" in first
    assert "joining" in first  # r2 has not appeared yet
    clock.now += 0.1
    view.feed(inbound("view", known(7.0, {"r1": (0.5, "job0")})))
    assert not view.refresh()  # within the period: nothing drawn
    clock.now += 0.2
    assert view.refresh()
    second = out.getvalue()[len(first) :]
    assert second.startswith(f"\x1b[{height}F")  # back to the top of the block
    assert "t =      7.0 s" in second and "measuring speed" in second  # 0.3 s is too short
    clock.now += 1.0
    view.feed(inbound("view", known(57.0, {"r1": (0.5, "job0")})))
    assert view.refresh()
    third = out.getvalue()[len(first) + len(second) :]
    assert f"{55.0 / 1.3:.1f}x real time" in third  # 55 s simulated over 1.3 s of wall time
    before = len(out.getvalue())
    view.say("cams run: fault injected")
    said = out.getvalue()[before:]
    assert said.startswith(f"\x1b[{height}F\x1b[Jcams run: fault injected\n")  # block erased
    assert said.count("\n") == 1 + height and "\x1b[" not in said.split("\n", 1)[1][:2]


def test_death_and_the_end_of_the_mission(tmp_path, plugin_path):
    mission = load_mission(dwell_mission(tmp_path))
    out = io.StringIO()
    view = LiveView(mission, out, tty=False)
    assert view.period == 5.0
    for r in ("r1", "r2"):
        view.feed(inbound("alive", ident=r, alive=True))
    view.feed(inbound("view", known(3.0, {"r1": (0.5, "job0"), "r2": (0.5, "job1")})))
    view.feed(inbound("alive", ident="r2", alive=False))  # killed mid-mission
    board = known(9.0, {"r1": (0.5, "job0")})
    board.robots["r2"] = RobotView(task="job1", v=0.5, t=3.0)  # its newest state is old
    view.feed(inbound("view", board))
    view.feed(
        inbound("control", Control(sender="control", t=9.0, reason="succeeded: done"), ident="end")
    )
    view.feed(inbound("alive", ident="r1", alive=False))  # left after control/end
    view.close()
    lines = out.getvalue().splitlines()
    assert lines[0].startswith("live: dwell: t =      9.0 s") and "succeeded: done" in lines[0]
    assert "DEAD" in next(line for line in lines if "robot r2" in line)
    assert "ended" in next(line for line in lines if "robot r1" in line)


def test_the_view_takes_controls_newest_view_through_a_ring(tmp_path, plugin_path):
    mission = load_mission(dwell_mission(tmp_path))
    keys = Keys("dwell")
    ep = free_endpoint()
    hub = Bus(keys, BusConfig(mode="router", listen=(ep,)))
    watcher = Bus(keys, BusConfig(mode="client", connect=(ep,)))
    try:
        hub.subscribe(keys.all())  # as control's recorder does
        live = LiveView(mission, io.StringIO(), tty=False)
        live.subscribe(watcher)
        fed = []
        original = live.feed
        live.feed = lambda item: (fed.append(item), original(item))[1]
        deadline = time.monotonic() + 10
        while live.robots["r1"].t < 5.0 and time.monotonic() < deadline:
            for i in range(1, 51):
                hub.show(
                    keys.view(), known(i / 10, {"r1": (i / 100, "job0")}, {"job0": (i / 50, "r1")})
                )
            watcher.poll(0.05)  # wait a little for delivery, then look at the ring
            live.pull()
        assert live.robots["r1"].t == 5.0 and live.robots["r1"].speed == 0.5
        assert live.tasks["job0"].progress == 1.0 and live.tasks["job0"].done
        assert live.sim_time == 5.0
        assert len(fed) < 50  # not one decode per sample: only the newest of each pull
        assert hub.poll(0.2) is None  # shown to other sessions only, not to the publisher's own
        live.close()
    finally:
        watcher.close()
        hub.close()


def test_a_view_naming_robots_the_mission_lacks_adds_no_rows(tmp_path, plugin_path):
    """A task the file lacks is one added at run time (cams task add): it gets a row."""
    mission = load_mission(dwell_mission(tmp_path))
    live = LiveView(mission, io.StringIO(), tty=False)
    live.feed(
        inbound(
            "view",
            known(4.0, {"r1": (0.3, "job0"), "ghost": (9.0, None)}, {"nope": (0.5, "ghost")}),
        )
    )
    assert list(live.robots) == ["r1", "r2"]
    assert list(live.tasks) == [t.id for t in mission.tasks] + ["nope"]
    assert live.robots["r1"].speed == 0.3 and live.sim_time == 4.0
    assert "robot ghost" not in "\n".join(live.lines())
    assert "task  nope                 (added)          50%" in "\n".join(live.lines())


def test_a_fleet_that_does_not_fit_folds_to_a_line_per_behaviour(
    tmp_path, plugin_path, monkeypatch
):
    robots = tuple(f"r{i}" for i in range(30))
    mission = load_mission(dwell_mission(tmp_path, robots=robots, work=(3.0, 3.0)))
    monkeypatch.setattr(
        "cams.runtime.live.shutil.get_terminal_size", lambda: os.terminal_size((120, 20))
    )
    out = io.StringIO()
    view = LiveView(mission, out, tty=True, clock=FakeClock())
    for i, r in enumerate(robots):
        view.feed(inbound("alive", ident=r, alive=i != 7))
    busy = {r: (0.5, "job0") if i < 10 else (0.0, None) for i, r in enumerate(robots)}
    view.feed(inbound("view", known(2.0, busy)))
    view.draw()
    lines = out.getvalue().split("\n")[:-1]  # the last is the erase-below code
    assert len(lines) == 1 + 2 + len(mission.tasks) <= 19  # header, dwell + idle, tasks
    busy = next(line for line in lines if "robots dwell" in line)
    idle = next(line for line in lines if "robots idle" in line)
    assert " 10 (1 DEAD, 9 alive)" in busy and "mean 0.50 m/s" in busy
    assert " 20 (20 alive)" in idle and "mean 0.00 m/s" in idle
    assert not any("robot r" in line for line in lines)


def test_a_team_that_fits_keeps_a_line_per_robot_in_log_blocks(tmp_path, plugin_path):
    mission = load_mission(dwell_mission(tmp_path, robots=tuple(f"r{i}" for i in range(8))))
    out = io.StringIO()
    view = LiveView(mission, out, tty=False, clock=FakeClock())
    view.draw()
    assert sum("  robot r" in line for line in out.getvalue().splitlines()) == 8


def test_a_fleet_and_its_tasks_fold_to_fit_a_100_by_30_terminal(monkeypatch):
    mission = load_mission(ROOT / "missions" / "fleet-32.toml")
    monkeypatch.setattr(
        "cams.runtime.live.shutil.get_terminal_size", lambda: os.terminal_size((100, 30))
    )
    out = io.StringIO()
    view = LiveView(mission, out, tty=True, clock=FakeClock())
    ids = [t.id for t in mission.tasks]
    holders = {tid: r.id for tid, r in zip(ids[5:20], mission.robots, strict=False)}
    robots = {r.id: (0.4, None) for r in mission.robots} | {r: (0.4, t) for t, r in holders.items()}
    states = ["completed"] * 5 + ["underway"] * 15 + ["ready"] * (len(ids) - 20)
    tasks = {
        tid: TaskView(
            progress=1.0 if st == "completed" else 0.5 if st == "underway" else 0.0,
            holder=holders.get(tid),
            done=st == "completed",
            state=st,
        )
        for tid, st in zip(ids, states, strict=True)
    }
    shown = known(3.0, {})
    shown.robots = known(3.0, robots).robots
    shown.tasks = tasks
    view.feed(inbound("view", shown))
    view.draw()
    view.draw(now=1e9)  # a redraw: in place, over the block before
    first, second = out.getvalue().split("\x1b[J")[:2]
    height = first.count("\n")
    assert 1 + len(mission.robots) + len(ids) > 30  # a line each would not fit
    assert height <= 29  # the cursor's line stays free: the block never scrolls
    assert second.startswith(f"\x1b[{height}F")  # drawn over the block before
    rows = first.replace("\x1b[K", "").split("\n")  # each line erases what was right of it
    folded = [row for row in rows if row.startswith("  tasks ")]
    assert folded and not any(row.startswith("  task  ") for row in rows)
    counts: dict[str, int] = {}
    for row in folded:  # "  tasks BEHAVIOUR STATE N, mean P%[, held by ...]"
        state, n = row.split()[2], int(row.split()[3].rstrip(","))
        counts[state] = counts.get(state, 0) + n
    assert counts == {"underway": 15, "ready": len(ids) - 20, "completed": 5}
    assert "underway" in folded[0] and "completed" in folded[-1]  # the busiest first
    assert all(len(row) <= 99 for row in rows)


def test_the_operators_commands_and_their_answers_are_lines_of_their_own(tmp_path, plugin_path):
    mission = load_mission(dwell_mission(tmp_path))
    out = io.StringIO()
    view = LiveView(mission, out, tty=False)
    view.feed(inbound("view", known(4.0, {"r1": (0.3, "job0")})))
    told = Control(sender="operator", t=0.0, reason="dump full", task="job0", ref="a1")
    view.feed(inbound("control", told, ident="cancel"))
    view.feed(inbound("control", Control(sender="control", t=4.0, reason="accepted"), "reply"))
    refusal = "control/cancel: task 'job0' is canceled already"
    view.feed(inbound("control", Control(sender="control", t=4.0, reason=refusal), "reply"))
    view.feed(inbound("control", Control(sender="operator", t=0.0, reason="r1@3:stall"), "fault"))
    view.feed(inbound("control", Control(sender="r1", t=0.0, reason="", task="job0"), "cancel"))
    view.feed(inbound("control", Control(sender="r1", t=0.0, reason="accepted"), "reply"))
    said = [line for line in out.getvalue().splitlines() if line.startswith("t=")]
    assert said == [  # not the launcher's fault (it says those), nor a robot's forgery
        "t=4.0 s operator: cancel job0 dump full",
        "t=4.0 s   accepted",
        f"t=4.0 s   refused: {refusal}",
    ]
