import json
import threading
import time

import pytest
from conftest import dwell_mission

from cams.config.mission import load_mission
from cams.net.bus import Bus, BusConfig, Inbound, Keys, free_endpoint
from cams.net.messages import Activity, Clock, Control, Event, Progress, State
from cams.net.record import read_recording
from cams.runtime.mission_control import MissionControl

SUMMARY_KEYS = {"mission", "result", "sim_time", "tasks", "robots", "collisions", "messages"}
TASK_KEYS = {
    "id",
    "behavior",
    "done",
    "progress",
    "done_by",
    "started",
    "finished",
    "holders",
    "handovers",
    "state",
    "reason",
}
ROBOT_KEYS = {
    "id",
    "alive",
    "distance",
    "energy",
    "replans",
    "takeovers",
    "final_pose",
    "min_clearance",
    "min_separation",
    "collisions",
}


def state(robot, t, tick):
    return State(
        robot=robot,
        tick=tick,
        t=t,
        pose=[1.0, 2.0, 0.0],
        v=0.0,
        omega=0.0,
        wheels=[0.0, 0.0],
        distance=t,
        energy=10 * t,
        clearance=5.0 - t,
        task=None,
        replans=0,
        takeovers=0,
        team_sent=0,
        refused=0,
        sent=1,
        received=2,
        dropped=0,
    )


@pytest.fixture
def control_run(tmp_path, plugin_path):
    """Start MissionControl in a thread; yield (start(mission_path, **kw) -> robots, keys)."""
    ep = free_endpoint()
    made = {}

    def start(path, robots=("r1", "r2"), **kw):
        mission = load_mission(path)
        keys = Keys(mission.id)
        hub = Bus(keys, BusConfig(mode="router", listen=(ep,)))
        control = MissionControl(mission, hub, tmp_path / "run", speed=float("inf"), **kw)
        outcome = {}
        thread = threading.Thread(target=lambda: outcome.update(r=control.run()), daemon=True)
        buses = {}
        for r in robots:
            b = Bus(keys, BusConfig(mode="client", connect=(ep,)))
            b.subscribe(keys.clock())
            b.subscribe(keys.control())
            b.token(keys.alive(r))
            buses[r] = b
        made.update(hub=hub, thread=thread, buses=buses, outcome=outcome, control=control)
        thread.start()
        return buses, keys, control, outcome, thread

    yield start
    for b in made.get("buses", {}).values():
        b.close()
    if "thread" in made:
        made["control"].aborted = "test teardown"
        made["thread"].join(30)
        made["hub"].close()


def serve(buses, keys, behave, until):
    """Act as scripted robots: on each clock tick call behave(robot, bus, tick), then ack
    with a state (unless behave returned False)."""
    ended = False
    while not ended:
        for r, bus in list(buses.items()):
            got = bus.poll(0.01)
            if got is None:
                continue
            if got.kind == "control" and got.ident == "end":
                ended = True
            elif isinstance(got.message, Clock):
                if behave(r, bus, got.message) is not False:
                    bus.put(keys.state(r), state(r, got.message.t, got.message.tick))
        if until():
            break


def test_lockstep_ledger_and_summary(tmp_path, control_run):
    path = dwell_mission(tmp_path, work=(1.0,))
    buses, keys, control, outcome, thread = control_run(path)
    seen = {"r1": [], "r2": []}

    def behave(r, bus, clock):
        # lockstep: nobody ever sees tick k+1 before every live robot acked tick k
        assert all(not ticks or ticks[-1] >= clock.tick - 1 for ticks in seen.values())
        seen[r].append(clock.tick)
        if r == "r1":
            if clock.tick == 1:  # the ledger credits only the holder, per its activity
                bus.put(
                    keys.activity(r),
                    Activity(
                        robot=r, t=0.0, task="job0", behavior="dwell", progress=0.0, motivation={}
                    ),
                )
            p = min(1.0, clock.tick / 10)
            bus.put(
                keys.progress(r, "job0"),
                Progress(task="job0", t=clock.t, robot=r, progress=p, done=p >= 1.0),
            )

    serve(buses, keys, behave, until=lambda: not thread.is_alive())
    thread.join(30)
    assert outcome["r"][0] == "succeeded"
    assert seen["r1"] == list(range(1, 11)) and seen["r2"] == list(range(1, 11))
    s = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert set(s) == SUMMARY_KEYS
    assert s["result"] == "succeeded" and s["mission"] == "dwell"
    assert s["sim_time"] == pytest.approx(1.0)
    (task,) = s["tasks"]
    assert set(task) == TASK_KEYS
    assert task["done"] and task["done_by"] == "r1" and task["holders"] == ["r1"]
    assert task["started"] == pytest.approx(0.1) and task["finished"] == pytest.approx(1.0)
    for r in s["robots"]:
        assert set(r) == ROBOT_KEYS
        assert r["alive"] and r["distance"] == pytest.approx(1.0)
        assert r["min_clearance"] == pytest.approx(4.0)  # 5 - t at the last tick
        assert r["min_separation"] == pytest.approx(-0.8)  # both scripted on one spot
        assert r["collisions"] == 1  # from the first tick on, one contact
    assert s["collisions"] == 1
    assert s["messages"]["dropped_malformed"] == 0
    assert s["messages"]["sent"] >= 10 + 2  # control's ticks + the robots' reported counts
    keys_seen = {rec.key for rec in read_recording(tmp_path / "run")}
    assert {
        keys.clock(),
        keys.state("r1"),
        keys.progress("r1", "job0"),
        keys.alive("r1"),
        keys.event("r1"),  # the collision, for each robot
        keys.event("r2"),
        keys.control("contact"),  # both told to stop
    } <= keys_seen


def test_dead_and_hung_robot_do_not_stall(tmp_path, control_run):
    path = dwell_mission(tmp_path, work=(1.0,), time_limit=2.0)
    buses, keys, control, outcome, thread = control_run(path, ack_timeout=0.3)

    def behave(r, bus, clock):
        if r == "r2":
            if clock.tick == 3:
                return False  # hung for one tick: control goes on after the ack timeout
            if clock.tick == 5:
                buses.pop("r2").close()  # dies: liveliness drops it from the lockstep
                return False
        return None

    serve(buses, keys, behave, until=lambda: not thread.is_alive())
    thread.join(30)
    result, reason = outcome["r"]
    assert result == "timeout" and "time limit" in reason
    s = json.loads((tmp_path / "run" / "summary.json").read_text())
    alive = {r["id"]: r["alive"] for r in s["robots"]}
    assert alive == {"r1": True, "r2": False}
    assert s["sim_time"] == pytest.approx(2.0)
    assert not s["tasks"][0]["done"] and s["tasks"][0]["holders"] == []


def test_join_timeout_names_missing_robot(tmp_path, control_run):
    path = dwell_mission(tmp_path)
    buses, keys, control, outcome, thread = control_run(path, robots=("r1",), join_timeout=0.5)
    thread.join(30)
    result, reason = outcome["r"]
    assert result == "failed" and "r2" in reason


def test_clock_waits_for_the_operator_it_was_told_to(tmp_path, control_run):
    """``cams run`` strikes faults from its own session: tick 1 must not pass it by."""
    path = dwell_mission(tmp_path, work=(1.0,), time_limit=1.0)
    buses, keys, control, outcome, thread = control_run(
        path, wait_for=("operator",), join_timeout=1.0
    )
    thread.join(30)
    result, reason = outcome["r"]
    assert result == "failed" and reason.endswith(": operator")  # the robots had joined
    assert control.tick == 0  # not one tick went out without it


def test_clock_starts_once_the_operator_is_there(tmp_path, control_run):
    path = dwell_mission(tmp_path, work=(1.0,), time_limit=1.0)
    buses, keys, control, outcome, thread = control_run(path, wait_for=("operator",))
    ticks = []
    with Bus(keys, BusConfig(mode="client", connect=control.bus.config.listen)) as operator:
        operator.token(keys.alive("operator"))
        serve(buses, keys, lambda r, bus, clock: ticks.append(clock.tick), lambda: False)
    thread.join(30)
    assert outcome["r"][0] == "timeout" and ticks[0] == 1


def test_pause_resume_and_abort_from_any_client(tmp_path, control_run):
    path = dwell_mission(tmp_path, work=(1.0,), time_limit=3.0)
    buses, keys, control, outcome, thread = control_run(path)

    paused_at = {}

    def behave(r, bus, clock):
        if r == "r1" and clock.tick == 5:
            bus.put(keys.control("pause"), Control(sender="ops", t=clock.t, reason="look"))
            paused_at["tick"] = clock.tick
        if r == "r1" and clock.tick == 12:
            bus.put(keys.control("abort"), Control(sender="ops", t=clock.t, reason="enough"))

    # serve until paused, then check the clock stands still, then resume
    serve(buses, keys, behave, until=lambda: "tick" in paused_at)
    last = {r: 5 for r in buses}
    quiet_until = time.monotonic() + 0.5
    while time.monotonic() < quiet_until:
        for r, bus in buses.items():
            got = bus.poll(0.01)
            if got is not None and isinstance(got.message, Clock):
                last[r] = got.message.tick
                bus.put(keys.state(r), state(r, got.message.t, got.message.tick))
    assert max(last.values()) <= 6  # at most the tick already in flight
    buses["r1"].put(keys.control("resume"), Control(sender="ops", t=0.0, reason=""))
    serve(buses, keys, behave, until=lambda: not thread.is_alive())
    thread.join(30)
    result, reason = outcome["r"]
    assert result == "failed" and reason == "enough"


def test_control_counts_a_robots_team_messages_by_number(tmp_path, plugin_path):
    """A repeat or an unnumbered message stands in for none still to come; one that comes
    early waits for those before it; a rejoining robot's team_sent ends the wait for what
    it sent while control could not hear (restarted)."""
    mission = load_mission(dwell_mission(tmp_path))
    keys = Keys(mission.id)
    bus = Bus(keys, BusConfig(mode="router", listen=(free_endpoint(),)))
    try:
        control = MissionControl(mission, bus, tmp_path / "run")

        def take(message, kind="activity"):
            control.handle(Inbound(keys.activity("r1"), kind, "r1", message, 0.0))

        def activity(n):
            return Activity(
                robot="r1", t=0.0, task=None, behavior=None, progress=0.0, motivation={},
                pose=[0.0, 0.0, 0.0], done={}, n=n,
            )  # fmt: skip

        for n in (1, 1, 0, 3):
            take(activity(n))
        assert control.heard.floor("r1") == 1
        take(activity(2))
        assert control.heard.floor("r1") == 3
        control.tick, control.robots["r1"].alive = 5, True
        detail = {"tick": 5, "team_sent": 7}
        take(Event(robot="r1", t=0.5, event="rejoining", task=None, detail=detail), "event")
        assert control.heard.floor("r1") == 7
        take(activity(6))  # late: sent before it asked back, awaited by nobody
        take(activity(8))
        assert control.heard.floor("r1") == 8
    finally:
        bus.close()
