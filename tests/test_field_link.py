"""The field clock first-class (issue 28, item 4): pause, lost link, release, rejoin, stop.

On ``clock = "wall"`` nothing of mission control's paces the robots, so a pause, a
link lost (``[mission] lost_link``, ``lost_link_timeout``), a restarted robot and a
node that ends each need their own way to hold or take up a body
(:mod:`cams.runtime.link`, :mod:`cams.runtime.field_control`). The end-to-end test
runs one mission of real processes over real zenoh on 127.0.0.1 and drives the
operator's verbs through the real CLI; the others need no bus.
"""

import dataclasses
import os
import signal
import subprocess
import time

import pytest
from conftest import CAMS, ROOT, summary, tick_until

from cams.cli import EXIT_FAILED, EXIT_INVALID, main
from cams.config.mission import load_mission
from cams.net.bus import Bus, BusConfig, Inbound, Keys, free_endpoint
from cams.net.messages import Control
from cams.runtime.link import PAUSED, Link
from cams.runtime.robot_process import RobotProcess

#: Two robots on lanes 6 m apart, each driving 54 m east at 5 x real time; each may run
#: one task only (r2's behaviour is return_to_base: PP to its goal), so no takeover muddles
#: who drives where.
MISSION = """
[mission]
id = "link"
seed = 5
time_limit = 600.0
speed = 5.0
tick = 0.1
clock = "wall"

[terrain]
generator = "flat"
size = [24, 120]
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

[[robots]]
id = "r1"
model = "atrv-mini"
start = [2.0, 3.0, 0.0]
behaviors = ["path_planner"]

[[robots]]
id = "r2"
model = "atrv-mini"
start = [2.0, 9.0, 0.0]
behaviors = ["return_to_base"]

[[tasks]]
id = "south"
behavior = "path_planner"
goal = [56.0, 3.0, 0.0]

[[tasks]]
id = "north"
behavior = "return_to_base"
goal = [56.0, 9.0, 0.0]
"""
ROBOTS = ("r1", "r2")
HELD = 10  # states a held robot must send standing still


class Watch:
    """The test's own session on the mission's bus: every robot's states, events and token."""

    def __init__(self, endpoint):
        self.bus = Bus(Keys("link"), BusConfig(mode="client", connect=(endpoint,)))
        for key in (self.bus.keys.state(), self.bus.keys.event()):
            self.bus.subscribe(key)
        self.bus.watch_liveliness(self.bus.keys.alive())
        self.states = {r: [] for r in ROBOTS}
        self.events = {r: [] for r in ROBOTS}
        self.alive = {}

    def until(self, done, what, limit=120.0):
        """Take in what comes until ``done()``; a hang guard, not a speed target."""
        deadline = time.monotonic() + limit
        while not done():
            assert time.monotonic() < deadline, f"not within {limit:g} s: {what}"
            got = self.bus.poll(0.5)
            if got is None:
                continue
            if got.kind == "alive":
                self.alive[got.ident] = got.alive
            elif got.kind == "state":
                self.states[got.ident].append(got.message)
            elif got.kind == "event":
                self.events[got.ident].append(got.message)

    def last(self, robot):
        return self.states[robot][-1] if self.states[robot] else None

    def moving(self, robot):
        s = self.last(robot)
        return s is not None and s.v > 0.1

    def kinds(self, robot):
        return [e.event for e in self.events[robot]]

    def held(self, robot, heard=False):
        """Whether ``robot`` stands: HELD states at rest since it last moved, all where it
        stopped, its clock still (``heard``: HELD sent after it heard anyone since it stopped).
        """
        states = self.states[robot]
        moved = max((i for i, s in enumerate(states) if s.v or s.wheels != [0.0, 0.0]), default=-1)
        rest = states[moved + 1 :]
        where = [(s.omega, s.pose, s.tick, s.t) for s in rest]
        assert where == where[:1] * len(where), where  # at rest, where it stopped, time still
        if heard and rest:
            rest = [s for s in rest if s.received > rest[0].received]
        return len(rest) >= HELD


@pytest.fixture
def watch():
    made = []

    def start(endpoint):
        made.append(Watch(endpoint))
        return made[-1]

    yield start
    for w in made:
        w.bus.close()


def sent(*args):
    """A real ``cams`` operator verb, in a process of its own: it says it sent the command."""
    done = subprocess.run(
        [*CAMS, *args, "--join-timeout", "60"],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=ROOT,
    )
    assert done.returncode == 0 and f"sent control/{args[0]}" in done.stdout, done


def log_says(processes, robot, text, limit=120.0):
    """Until ``robot``'s log holds ``text`` (the bus is frozen: its log is the only window)."""
    deadline = time.monotonic() + limit
    while text not in processes.log(robot):
        assert time.monotonic() < deadline, processes.log(robot)
        time.sleep(0.1)  # polling a file another process writes


# ---------------------------------------------------------------- end to end
@pytest.mark.slow
def test_pause_lost_link_release_rejoin_and_stop_on_the_field_clock(tmp_path, processes, watch):
    """One mission, every hold: a pause stops both robots where they are until resume; a
    frozen mission control (SIGSTOP: it routes, so nobody hears anybody) makes each hold
    within lost_link_timeout and stay held once the link is back, until released (one,
    then all); a robot killed (SIGKILL) and one ended (SIGTERM: it leaves with its wheels
    at zero) each go on from their last state when started afresh, with no teleport. The
    mission succeeds."""
    mission = tmp_path / "link.toml"
    mission.write_text(MISSION)
    ep, out = free_endpoint(), tmp_path / "run"
    by_file, by_run = ["--mission", str(mission), "--connect", ep], ["--run", str(out)]
    control = processes.start(
        "control", "control", "--mission", str(mission), "--out", str(out), "--listen", ep
    )
    robots = {
        r: processes.start(r, "robot", "--mission", str(mission), "--id", r, "--connect", ep)
        for r in ROBOTS
    }
    w = watch(ep)
    w.until(lambda: all(w.moving(r) for r in ROBOTS), "both robots under way")

    # -- pause: every robot at rest, where it stood, its clock still; resume: on again
    sent("pause", *by_file, "--reason", "look")
    w.until(lambda: all(w.held(r) for r in ROBOTS), "both held by the pause")
    paused = {r: w.last(r) for r in ROBOTS}
    sent("resume", *by_run)
    w.until(lambda: all(w.moving(r) for r in ROBOTS), "both under way again")
    for r in ROBOTS:
        assert w.last(r).t > paused[r].t and w.last(r).pose[0] > paused[r].pose[0]

    # -- lost link: control frozen; each robot holds within lost_link_timeout and stays held
    os.kill(control.pid, signal.SIGSTOP)
    try:
        for r in ROBOTS:
            log_says(processes, r, "link lost")
    finally:
        os.kill(control.pid, signal.SIGCONT)
    w.until(lambda: all("link_back" in w.kinds(r) for r in ROBOTS), "the link back")
    w.until(lambda: all(w.held(r, heard=True) for r in ROBOTS), "both still held, hearing")
    for r in ROBOTS:
        lost = next(e for e in w.events[r] if e.event == "link_lost")
        assert 2.0 <= lost.detail["silent"] < 3.0, lost  # lost_link_timeout, 2 wall s
        assert "released" not in w.kinds(r)  # lost_link = "hold": the link alone is not enough

    # -- release: one robot, then every robot
    sent("release", "r2", *by_file)
    w.until(lambda: w.moving("r2") and "released" in w.kinds("r2"), "r2 released")
    assert not w.moving("r1") and "released" not in w.kinds("r1")
    released = next(e for e in w.events["r2"] if e.event == "released")
    assert released.detail == {"by": "operator"} and released.task is None
    sent("release", "--all", *by_run)
    w.until(lambda: w.moving("r1"), "r1 released")

    # -- r2 killed and r1 ended by SIGTERM (its body at rest first, and said so); each
    # started afresh goes on from its last state: the next quantum, where it stood
    w.until(lambda: not w.bus.pending(), "what came so far")
    assert all(w.moving(r) for r in ROBOTS)
    robots["r2"].send_signal(signal.SIGKILL)
    robots["r1"].send_signal(signal.SIGTERM)
    assert robots["r2"].wait(60) == -signal.SIGKILL
    assert robots["r1"].wait(60) == 128 + signal.SIGTERM
    w.until(  # r1's last word may come after its token's loss
        lambda: not any(w.alive.get(r, True) for r in ROBOTS) and w.last("r1").wheels == [0, 0],
        "both tokens gone, r1's last state",
    )
    moved, stopped = w.states["r1"][-2:]  # its last quantum, then its last word
    assert (stopped.v, stopped.omega) == (0.0, 0.0) and moved.v > 0.1, (moved, stopped)
    assert (stopped.tick, stopped.pose) == (
        moved.tick,
        moved.pose,
    )  # where its last quantum left it
    for r in ROBOTS:
        robots[r] = processes.start(
            f"{r}.again", "robot", "--mission", str(mission), "--id", r, "--connect", ep
        )

    def under_way(r):
        resumed = [e.detail["tick"] for e in w.events[r] if e.event == "resumed"]
        return resumed and any(s.tick > resumed[0] and s.v > 0.1 for s in w.states[r])

    w.until(lambda: all(under_way(r) for r in ROBOTS), "both back under way")
    for r in ROBOTS:
        resumed = next(e for e in w.events[r] if e.event == "resumed").detail
        old = [s for s in w.states[r] if s.tick <= resumed["tick"]]
        first = next(s for s in w.states[r] if s.tick > resumed["tick"])
        assert (resumed["tick"], resumed["pose"]) == (old[-1].tick, old[-1].pose)
        assert first.tick == old[-1].tick + 1 and first.t == pytest.approx(old[-1].t + 0.1)
        assert first.pose == pytest.approx(old[-1].pose, abs=0.15)
        assert old[-1].distance <= first.distance < old[-1].distance + 0.15

    assert control.wait(240) == 0, processes.log("control")
    for r, proc in robots.items():
        assert proc.wait(60) == 0, processes.log(f"{r}.again")
    s = summary(out)
    assert s["result"] == "succeeded", s
    assert [(t["id"], t["done_by"]) for t in s["tasks"]] == [("south", "r1"), ("north", "r2")]


# ---------------------------------------------------------------- bad input, no bus
def test_release_of_a_robot_the_mission_lacks_is_refused_in_one_line(tmp_path, capsys):
    mission = tmp_path / "link.toml"
    mission.write_text(MISSION)
    assert main(["release", "r9", "--mission", str(mission)]) == EXIT_INVALID
    err = capsys.readouterr().err
    assert err == "cams release: mission link has no robot 'r9' (its robots: r1, r2)\n"
    with pytest.raises(SystemExit) as neither:  # argparse: a robot or --all, exactly one
        main(["release", "--mission", str(mission)])
    assert neither.value.code == EXIT_INVALID
    assert "one of the arguments ROBOT --all is required" in capsys.readouterr().err


def test_operator_verb_with_nobody_listening_exits_1_saying_where(tmp_path, capsys):
    mission = tmp_path / "link.toml"
    mission.write_text(MISSION)
    ep = free_endpoint()
    args = ["--mission", str(mission), "--connect", ep, "--join-timeout", "0.5"]
    assert main(["pause", *args]) == EXIT_FAILED
    err = capsys.readouterr().err
    assert err.startswith(f"cams pause: could not join {ep} within 0.5 s: "), err
    assert "\n" not in err.rstrip("\n")


# ---------------------------------------------------------------- ending, in process
@pytest.mark.parametrize("ended", [None, "control/end: succeeded"])
def test_a_node_that_ends_stops_its_body_and_says_so_unless_control_ended_it(tmp_path, ended):
    """close(): zero velocity and the driver closed first; a node control did not end
    publishes its last state, wheels at zero, where its last tick left it."""
    path = tmp_path / "link.toml"
    path.write_text(MISSION)
    bus = Bus(Keys("link"), BusConfig(mode="peer", listen=(free_endpoint(),)))
    put, states = bus.put, []
    bus.put = lambda key, message: (states.append(message), put(key, message))
    node = RobotProcess(load_mission(path), "r1", bus)
    try:
        assert tick_until(node, lambda: node.driver.odometry().v > 0.5, 100) < 100
        moving = states[-1]
        node.ended = ended
        node.close()
    finally:
        bus.close()
    assert node.driver.odometry().v == 0.0 and node.driver._wheels == (0.0, 0.0)
    if ended:
        assert states[-1] is moving  # control has gone: nothing more to say
        return
    last = states[-1]
    assert (last.v, last.omega, last.wheels) == (0.0, 0.0, [0.0, 0.0]) and moving.v > 0.5
    assert (last.tick, last.pose) == (moving.tick, moving.pose)


# ---------------------------------------------------------------- the holds, by hand
@pytest.fixture
def info(tmp_path):
    path = tmp_path / "link.toml"
    path.write_text(MISSION)
    return load_mission(path).file.mission


def watching(info, **kw):
    """A robot's Link on this mission (``kw``: [mission] keys), and the events it emitted."""
    said = []
    link = Link("r1", dataclasses.replace(info, **kw), lambda kind, **d: said.append((kind, d)))
    link.watch()
    return link, said


def control(cmd, sender="control", reason="", robot=None, t=1.0):
    msg = Control(sender=sender, t=t, reason=reason, robot=robot)
    return Inbound(f"cams/link/control/{cmd}", "control", cmd, msg, 0.0)


def from_robot(kind, robot, alive=None):
    return Inbound(f"cams/link/robot/{robot}/{kind}", kind, robot, None, 0.0, alive)


def test_a_pause_holds_until_resumed_and_a_stale_beat_cannot_end_it(info):
    link, said = watching(info)
    link.hear(control("beat"))
    assert not link.holds() and not link.begun  # a beat at t > 0: a mission under way
    link.hear(control("pause", "operator"))
    assert link.holds()
    link.hear(control("beat"))  # sent before mission control heard the pause
    assert link.holds()
    link.hear(control("beat", reason=PAUSED))
    link.hear(control("beat"))  # mission control heard the operator's resume
    assert not link.holds()
    link.hear(control("beat", reason=PAUSED))  # a robot that missed the pause is held too
    assert link.holds()
    link.hear(control("resume", "operator"))
    assert not link.holds()
    link.hear(control("pause", "r2"))  # a robot's word is not the operator's
    assert not link.holds() and said == []
    link.hear(control("beat", t=0.0))
    assert link.begun


@pytest.mark.parametrize("mode", ["hold", "resume"])
def test_a_robot_that_hears_nobody_holds_until_released_or_the_link_is_back(info, mode):
    link, said = watching(info, lost_link=mode)
    assert not link.holds()
    link.heard -= 2.5  # 2.5 wall s of silence
    assert not link.holds(quiet=False)  # unread input: it could not listen, not unheard
    link.looked -= 1.5  # nor did it listen for 1.5 s (a freeze): silence counts from now
    assert not link.holds()
    link.heard -= 2.5
    assert link.holds()
    assert said == [("link_lost", {"silent": pytest.approx(2.5, abs=0.1)})]
    link.hear(from_robot("state", "r1"))  # its own state, delivered back to it
    link.hear(from_robot("alive", "r2", alive=False))  # a token's loss
    assert link.lost and link.holds()
    link.hear(from_robot("activity", "r2"))  # a teammate: the link is back
    assert not link.lost and said[1] == ("link_back", {})
    if mode == "resume":
        assert not link.holds() and said[2:] == [("released", {"task": None, "by": "link"})]
        return
    assert link.holds()  # lost_link = "hold": until the operator's word
    link.hear(control("release", "operator", robot="r2"))  # another robot's release
    assert link.holds()
    link.hear(control("release", "operator"))  # every robot
    assert not link.holds() and said[2:] == [("released", {"task": None, "by": "operator"})]
