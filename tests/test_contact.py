"""Contact in the simulated world: bodies are discs, two that overlap touched (issue 35)."""

import math

import pytest
from conftest import dwell_mission, spied_node, summary

from cams.config.mission import load_mission
from cams.config.traffic import traffic_mode
from cams.net import messages
from cams.net.bus import Bus, BusConfig, Inbound, Keys, free_endpoint
from cams.net.messages import Clock, Control, Event, State
from cams.net.record import Recorder, read_recording
from cams.net.senders import SenderCheck
from cams.runtime.contact import COLLISION, Contacts, contacts_of
from cams.runtime.faults import wheels_told
from cams.runtime.mission_control import MissionControl
from cams.runtime.resume import rebuild


def state(robot, x, y, theta=0.0, v=0.0, t=0.1, tick=1, task=None):
    return State(
        robot=robot, tick=tick, t=t, pose=[x, y, theta], v=v, omega=0.0, wheels=[0.0, 0.0],
        distance=0.0, energy=0.0, clearance=None, task=task, replans=0, takeovers=0,
        team_sent=0, sent=0, received=0, dropped=0, refused=0,
    )  # fmt: skip


# ---------------------------------------------------------------- the gaps
def test_gaps_are_centre_distance_minus_both_radii():
    radii = {"a": 0.4, "b": 0.5, "c": 0.3}
    contacts = Contacts(radii)
    where = {"a": (0.0, 0.0), "b": (3.0, 4.0), "c": (0.0, 2.0)}
    assert contacts.update([state(r, *xy) for r, xy in where.items()]) == []

    def gap(p, q):  # the closed form
        return math.dist(where[p], where[q]) - radii[p] - radii[q]

    for r in radii:
        nearest = min(gap(r, o) for o in radii if o != r)
        assert contacts.min_separation(r) == pytest.approx(nearest)
    assert contacts.min_separation("a") == pytest.approx(2.0 - 0.7)  # a-c
    assert contacts.min_separation("b") == pytest.approx(math.hypot(3, 2) - 0.8)  # b-c
    assert contacts.count == 0 and contacts.collisions("a") == 0


def test_a_robot_never_beside_a_teammate_has_no_separation():
    contacts = Contacts({"a": 0.4, "b": 0.4})
    contacts.update([state("a", 0.0, 0.0)])  # alone: nothing to compare with
    assert contacts.min_separation("a") is None and contacts.min_separation("b") is None


def test_a_contact_counts_once_until_it_separates_and_again_when_it_touches_again():
    contacts = Contacts({"a": 0.4, "b": 0.4})
    seen = []
    # centre distances: apart, overlapping three ticks, a jiggle (1 cm apart: still the same
    # contact, APART), apart for real, overlapping again
    for tick, d in enumerate((1.0, 0.79, 0.5, 0.7, 0.81, 0.79, 0.9, 0.6), start=1):
        seen.append(contacts.update([state("a", 0.0, 0.0, tick=tick), state("b", d, 0.0)]))
    assert [len(s) for s in seen] == [0, 1, 0, 0, 0, 0, 0, 1]
    assert contacts.count == 2
    assert contacts.collisions("a") == contacts.collisions("b") == 2
    assert contacts.min_separation("a") == pytest.approx(0.5 - 0.8)
    first = seen[1][0]
    assert (first.a, first.b) == ("a", "b")  # in the mission's order
    assert first.gap == pytest.approx(0.79 - 0.8) and first.gap < 0
    assert first.at == pytest.approx((0.395, 0.0))


def test_a_robot_out_of_sight_keeps_its_pairs_as_they_were():
    contacts = Contacts({"a": 0.4, "b": 0.4, "c": 0.4})
    assert len(contacts.update([state("a", 0, 0), state("b", 0.5, 0), state("c", 5, 0)])) == 1
    contacts.update([state("a", 0, 0), state("c", 5, 0)])  # b missing (lost): not separated
    assert contacts.update([state("a", 0, 0), state("b", 0.5, 0), state("c", 5, 0)]) == []
    assert contacts.count == 1


def test_relative_speed_is_the_difference_of_the_velocity_vectors():
    contacts = Contacts({"a": 0.4, "b": 0.4})
    (c,) = contacts.update([state("a", 0, 0, 0.0, 1.0), state("b", 0.5, 0, math.pi, 0.5)])
    assert c.relative_speed == pytest.approx(1.5)  # head-on
    contacts = Contacts({"a": 0.4, "b": 0.4})
    (c,) = contacts.update([state("a", 0, 0, 0.0, 1.0), state("b", 0.5, 0, math.pi / 2, 1.0)])
    assert c.relative_speed == pytest.approx(math.sqrt(2))  # crossing at right angles
    contacts = Contacts({"a": 0.4, "b": 0.4})
    (c,) = contacts.update([state("a", 0, 0, 0.0, 1.0), state("b", 0.5, 0, 0.0, 1.0)])
    assert c.relative_speed == pytest.approx(0.0)  # abreast, same velocity


def test_the_events_and_what_a_recording_tells_of_them():
    contacts = Contacts({"a": 0.4, "b": 0.5})
    (c,) = contacts.update([state("a", 1, 2, task="dig"), state("b", 1.5, 2, v=0.2, t=0.2)])
    ea, eb = c.events()
    assert (ea.robot, ea.event, ea.task, ea.t) == ("a", COLLISION, "dig", 0.2)
    assert ea.detail == {"with": "b", "at": [1.25, 2.0], "relative_speed": 0.2, "gap": -0.4}
    assert eb.detail["with"] == "a" and eb.task is None
    for e in (ea, eb):  # what the bus carries
        assert messages.decode("event", messages.encode(e)) == e
    noise = Event(robot="a", t=0.2, event=COLLISION, task=None, detail={"with": [1]})
    assert contacts_of([ea, eb, noise]) == [
        c.__class__(a="a", b="b", t=0.2, at=(1.25, 2.0), relative_speed=0.2, gap=-0.4)
    ]
    again = Contacts({"a": 0.4, "b": 0.5})  # a control resumed: one contact, both robots in it
    for e in (ea, eb, noise):
        again.recorded(e)
    assert again.count == 1 and again.collisions("a") == again.collisions("b") == 1
    assert again.min_separation("a") == pytest.approx(-0.4)


def test_a_fleet_of_64_is_one_pass():
    ids = [f"r{i}" for i in range(64)]
    contacts = Contacts(dict.fromkeys(ids, 0.4))
    states = [state(r, 2.0 * (i % 8), 2.0 * (i // 8)) for i, r in enumerate(ids)]
    assert contacts.update(states) == []
    assert contacts.min_separation("r9") == pytest.approx(2.0 - 0.8)
    states[1] = state("r1", 0.5, 0.0)  # onto r0
    (c,) = contacts.update(states)
    assert (c.a, c.b) == ("r0", "r1") and contacts.count == 1


# ---------------------------------------------------------------- the switch
def test_traffic_mode_is_on_off_or_ghost(monkeypatch):
    monkeypatch.delenv("CAMS_TRAFFIC", raising=False)
    assert traffic_mode() == "on"
    for value, mode in (("", "on"), ("off", "off"), ("ghost", "ghost"), (" Ghost ", "ghost")):
        monkeypatch.setenv("CAMS_TRAFFIC", value)
        assert traffic_mode() == mode
    monkeypatch.setenv("CAMS_TRAFFIC", "phantom")
    with pytest.raises(ValueError, match="CAMS_TRAFFIC='phantom': expected one of on, off, ghost"):
        traffic_mode()


# ---------------------------------------------------------------- the robot stops
class Node:
    id = "r1"
    wheel_scale = 1.0
    collided = False


def told(command, reason, sender="control", node=None):
    node = node or Node()
    msg = Control(sender=sender, t=1.0, reason=reason)
    node.wheel_scale, node.collided = wheels_told(command, msg, node)
    return node


def test_a_contact_stops_the_wheels_for_good():
    assert (told("contact", "r1 r2").wheel_scale, told("contact", "r1 r2").collided) == (0, True)
    assert told("contact", "r2 r1").collided  # either of the two
    assert not told("contact", "r2 r3").collided  # another pair
    assert not told("contact", "r10 r2").collided  # a name is a whole word
    assert not told("contact", "r1 r2", sender="operator").collided  # only control says it
    slowed = told("fault", "r1@5:slow:0.5")
    assert (slowed.wheel_scale, slowed.collided) == (0.5, False)
    hit = told("contact", "r2 r1", node=slowed)
    assert (hit.wheel_scale, hit.collided) == (0.0, True)
    for later in ("r1@9:slow:1", "r1@9:slow:0.5"):  # the end of a slow fault, another one
        assert told("fault", later, node=hit).wheel_scale == 0.0


def test_senders_take_a_contact_from_mission_control_only():
    check = SenderCheck(["r1", "r2"])
    key = "cams/m/control/contact"
    ok = Control(sender="control", t=0, reason="r1 r2")
    assert check.refusal(key, "control", "contact", ok) is None
    for sender in ("r1", "operator"):
        forged = Control(sender=sender, t=0, reason="r1 r2")
        assert "not from mission control" in check.refusal(key, "control", "contact", forged)


def test_the_robot_node_stops_on_a_contact_naming_it(tmp_path, plugin_path):
    mission = load_mission(dwell_mission(tmp_path))
    keys = Keys(mission.id)
    with spied_node(mission, "r1") as (node, _sent):

        def control(cmd, reason, sender="control"):
            msg = Control(sender=sender, t=1.0, reason=reason)
            node.handle(Inbound(keys.control(cmd), "control", cmd, msg, 0.0))

        control("contact", "r2 r3")
        assert (node.wheel_scale, node.collided) == (1.0, False)
        control("contact", "r2 r1")
        assert (node.wheel_scale, node.collided) == (0.0, True)
        node.drive(2.0, 2.0)
        assert node._wheels == (0.0, 0.0)
        control("fault", "r1@5:slow:1", sender="operator")  # a slow fault's end
        assert (node.wheel_scale, node.collided) == (0.0, True)


# ---------------------------------------------------------------- mission control
@pytest.fixture
def control(tmp_path, plugin_path, monkeypatch):
    """A MissionControl on a real (unconnected) bus, its puts spied: (make(traffic), puts)."""
    made, puts = [], []

    def make(traffic=None):
        if traffic is None:
            monkeypatch.delenv("CAMS_TRAFFIC", raising=False)
        else:
            monkeypatch.setenv("CAMS_TRAFFIC", traffic)
        mission = load_mission(dwell_mission(tmp_path, robots=("r1", "r2", "r3")))
        bus = Bus(Keys(mission.id), BusConfig(mode="peer", listen=(free_endpoint(),)))
        made.append(bus)
        bus.put = lambda key, message: puts.append((key, message))
        c = MissionControl(mission, bus, tmp_path / f"run{len(made)}")
        for r in c.robots.values():
            r.alive = r.member = True
        return c

    yield make, puts
    for bus in made:
        bus.close()


def ticks(c, *poses):
    """Give control each robot's state per tick (None: no state) and let it look."""
    for tick, xs in enumerate(poses, start=1):
        c.tick, c.t = tick, round(0.1 * tick, 9)
        for rid, x in zip(("r1", "r2", "r3"), xs, strict=True):
            if x is not None:
                c.robots[rid].update(state(rid, x, 1.0, v=0.5, t=c.t, tick=tick))
        c.touch()


def test_control_tells_both_robots_and_stops_them(control):
    make, puts = control
    c = make()
    ticks(c, (1.0, 3.0, 9.0), (1.0, 1.7, 9.0), (1.0, 1.5, 9.0), (1.0, 3.0, 9.0))
    keys = c.keys
    events = [(k, m) for k, m in puts if isinstance(m, Event)]
    assert [k for k, _ in events] == [keys.event("r1"), keys.event("r2")]
    assert [m.robot for _, m in events] == ["r1", "r2"]
    assert all(m.event == COLLISION and m.t == pytest.approx(0.2) for _, m in events)
    assert events[0][1].detail["with"] == "r2" and events[1][1].detail["with"] == "r1"
    assert events[0][1].detail["gap"] == pytest.approx(0.7 - 0.8)
    stops = [(k, m) for k, m in puts if isinstance(m, Control)]
    assert stops == [(keys.control("contact"), Control(sender="control", t=0.2, reason="r1 r2"))]
    s = c.summary("timeout")
    assert s["collisions"] == 1
    robots = {r["id"]: r for r in s["robots"]}
    assert robots["r1"]["collisions"] == robots["r2"]["collisions"] == 1
    assert robots["r3"]["collisions"] == 0
    assert robots["r1"]["min_separation"] == pytest.approx(0.5 - 0.8)
    assert robots["r3"]["min_separation"] == pytest.approx(9.0 - 3.0 - 0.8)


def test_ghosts_are_recorded_and_counted_but_never_stopped(control):
    make, puts = control
    c = make("ghost")
    ticks(c, (1.0, 3.0, 9.0), (1.0, 1.5, 9.0), (1.0, 0.5, 9.0))
    assert len([m for _, m in puts if isinstance(m, Event)]) == 2
    assert not [m for _, m in puts if isinstance(m, Control)]
    assert c.summary("succeeded")["collisions"] == 1


def test_a_robot_out_of_the_lockstep_is_not_looked_at(control):
    make, puts = control
    c = make()
    c.robots["r2"].member = False  # failed or lost: not in play
    ticks(c, (1.0, 1.0, 9.0))
    assert not puts and c.summary("failed")["robots"][1]["min_separation"] is None


def test_a_bad_traffic_mode_stops_control_at_start_up(control):
    make, _ = control
    with pytest.raises(ValueError, match="CAMS_TRAFFIC"):
        make("phantom")


def test_a_resumed_control_counts_no_contact_twice(control, tmp_path):
    make, puts = control
    c = make()
    keys = c.keys
    rec = Recorder(tmp_path / "resumed", {"mission": "dwell"})
    t0 = 1000.0
    for rid in ("r1", "r2", "r3"):
        rec.write(t0, keys.alive(rid), None, True)
    c.robots["r1"].update(state("r1", 1.0, 1.0, t=0.1))
    c.robots["r2"].update(state("r2", 1.5, 1.0, t=0.1))
    (contact,) = c.contacts.update([c.robots["r1"].last, c.robots["r2"].last])
    for tick in (1, 2):
        clock = Clock(tick=tick, t=0.1 * tick, dt=0.1, sent={})
        rec.write(t0 + tick, keys.clock(), messages.encode(clock), None)
        for rid, x in (("r1", 1.0), ("r2", 1.5), ("r3", 9.0)):
            s = state(rid, x, 1.0, t=0.1 * tick, tick=tick)
            rec.write(t0 + tick, keys.state(rid), messages.encode(s), None)
        if tick == 1:
            for e in contact.events():
                rec.write(t0 + tick, keys.event(e.robot), messages.encode(e), None)
    rec.close()
    again = make()
    rebuild(again, tmp_path / "resumed")
    for r in again.robots.values():
        r.alive = r.member = True
    again.touch()  # the pair still overlaps: the same contact
    assert again.contacts.count == 1
    assert [again.contacts.collisions(r) for r in ("r1", "r2", "r3")] == [1, 1, 0]
    assert again.contacts.min_separation("r1") == pytest.approx(-0.3)
    assert not [m for _, m in puts if isinstance(m, Event | Control)]


# ---------------------------------------------------------------- end to end
HEAD_ON = """
[mission]
id = "head-on"
seed = 5
time_limit = 40.0
speed = 1000.0
tick = 0.1

[terrain]
generator = "flat"
size = [20, 40]
resolution = 0.5

[alliance]
theta = 1.0
delta_fast = 5.0
delta_slow = 0.1
tau = 1.0
rho = 4.0
phi = 100.0
psi = 100.0
lambda = 100.0

# Each robot may run one task only: r1 drives east through r2's start, r2 west
# through r1's (return_to_base with a goal is PP to that goal).
[[robots]]
id = "r1"
model = "atrv-mini"
start = [4.0, 5.0, 0.0]
behaviors = ["path_planner"]

[[robots]]
id = "r2"
model = "atrv-mini"
start = [14.0, 5.0, 3.14159]
behaviors = ["return_to_base"]

[[tasks]]
id = "east"
behavior = "path_planner"
goal = [16.0, 5.0, 0.0]

[[tasks]]
id = "west"
behavior = "return_to_base"
goal = [2.0, 5.0, 3.14159]
"""
GOALS = {"r1": (16.0, 5.0), "r2": (2.0, 5.0)}


def head_on(tmp_path, launch, traffic):
    mission = tmp_path / "head-on.toml"
    mission.write_text(HEAD_ON)
    out = tmp_path / "run"
    run = launch(mission, out, "--speed", "max", "--quiet", env={"CAMS_TRAFFIC": traffic})
    code = run.wait()
    keys = Keys("head-on")
    events = []
    for rec in read_recording(out):
        if rec.payload is not None and keys.kind_of(rec.key)[0] == "event":
            e = messages.decode("event", rec.payload)
            if e.event == COLLISION:
                assert rec.key == keys.event(e.robot)  # on the robot's own key
                events.append(e)
    stops = [r for r in read_recording(out) if r.key == keys.control("contact")]
    return code, run.output, summary(out), events, stops


@pytest.mark.slow
def test_two_robots_head_on_collide_and_both_stop_there(tmp_path, launch):
    """Avoidance off (CAMS_TRAFFIC=off): they meet half-way, and stay where they touched."""
    code, output, s, events, stops = head_on(tmp_path, launch, "off")
    assert code == 1, output  # neither task can be finished: time limit or stranded
    assert s["collisions"] >= 1, output
    assert {e.robot for e in events} == {"r1", "r2"}
    first = {e.robot: e for e in events}
    assert first["r1"].detail["with"] == "r2" and first["r2"].detail["with"] == "r1"
    assert first["r1"].detail["gap"] < 0 and first["r1"].detail["relative_speed"] > 0.5
    at = first["r1"].detail["at"]
    assert at[0] == pytest.approx(9.0, abs=1.0) and at[1] == pytest.approx(5.0, abs=0.2)
    assert stops, "control/contact was not sent"
    for r in s["robots"]:
        assert r["collisions"] >= 1 and r["min_separation"] < 0, r
        # stopped where they touched: a radius from the midpoint, give or take a tick
        assert math.dist(r["final_pose"][:2], at) < 0.4 + 0.25, r
    assert not any(t["done"] for t in s["tasks"])


@pytest.mark.slow
def test_ghost_robots_are_recorded_touching_and_pass_through(tmp_path, launch):
    """CAMS_TRAFFIC=ghost: the same contact is recorded and counted, and nobody stops."""
    code, output, s, events, stops = head_on(tmp_path, launch, "ghost")
    assert code == 0, output
    assert s["collisions"] >= 1 and {e.robot for e in events} == {"r1", "r2"}
    assert not stops
    for r in s["robots"]:
        assert r["collisions"] >= 1 and r["min_separation"] < 0, r
        assert math.dist(r["final_pose"][:2], GOALS[r["id"]]) < 0.3, r
    assert all(t["done"] for t in s["tasks"])
