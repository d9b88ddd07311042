"""Shared hosts (issue 16): several robots in one ``cams host`` process, on a real zenoh bus.

Each hosted robot has its own session and liveliness token and fails on its own;
what every robot hears comes through one subscription per host, decoded once.
"""

import os
import subprocess
import threading
import time

import msgpack
import pytest
from conftest import CAMS, ROOT, dwell_mission, plugin_env, summary
from test_robot_faults import Recording, assert_ledger, mission_with, two_tasks

from cams.net.bus import Bus, BusConfig, Keys, free_endpoint
from cams.net.fanout import Fanout
from cams.net.messages import Clock, Control, Progress
from cams.net.record import read_recording
from cams.net.senders import SenderCheck

KEYS = Keys("h1")

CRASHY = '''
"""dwell with a bug that shows only on robot r2, once a third of its task is done."""
from cams_test_dwell import Dwell


class Crashy(Dwell):
    name = "crashy"

    def step(self, dt):
        if self.robot.id == "r2" and self.progress > 0.3:
            raise RuntimeError("crashy: a bug on r2")
        return super().step(dt)
'''


@pytest.fixture(scope="module")
def crashy_env(tmp_path_factory, plugin_path):
    """Child environment with the dwell plug-in and the crashy behaviour."""
    root = tmp_path_factory.mktemp("crashy")
    return plugin_env(
        root, "cams_test_crashy", CRASHY, {"crashy": "cams_test_crashy:Crashy"}, plugin_path
    )


@pytest.fixture
def observed():
    """What the fan-out's observer (a host's sense check and fault switch) was shown."""
    return []


class Pumped:
    """A fan-out driven as a host's loop drives it: pumped whenever its bell rings."""

    def __init__(self, client: BusConfig, observed: list):
        self.bell = threading.Event()
        exprs = [KEYS.clock(), KEYS.progress(), KEYS.control()]
        senders = SenderCheck(["r1", "r2"])
        self.fanout = Fanout(KEYS, client, senders, exprs, observed.append, self.bell)

    def heard(self, bus: Bus, timeout: float):
        """What ``bus`` hears within ``timeout`` wall seconds (None if nothing)."""
        deadline = time.monotonic() + timeout
        while True:
            self.bell.clear()
            self.fanout.pump()
            got = bus.poll(0.0)
            left = deadline - time.monotonic()
            if got is not None or left <= 0:
                return got
            self.bell.wait(left)


@pytest.fixture
def hosted(observed):
    """A router, a fan-out for clock, progress and control, and two node buses behind it."""
    ep = free_endpoint()
    client = BusConfig(mode="client", connect=(ep,))
    made = [Bus(KEYS, BusConfig(mode="router", listen=(ep,)))]
    try:
        pumped = Pumped(client, observed)
        try:
            made += [Bus(KEYS, client, fanout=pumped.fanout) for _ in range(2)]
            yield pumped, *made
        finally:
            pumped.fanout.close()
    finally:
        for bus in reversed(made):
            bus.close()


def test_a_host_decodes_each_message_once_for_all_its_nodes(hosted, observed):
    pumped, hub, a, b = hosted
    for bus in (a, b):
        for expr in (KEYS.clock(), KEYS.progress(), KEYS.control()):
            bus.subscribe(expr)  # all served by the one fan-out subscription
    deadline, got = time.monotonic() + 10, None
    while got is None and time.monotonic() < deadline:  # until the routes settle
        hub.put(KEYS.clock(), Clock(tick=1, t=0.1, dt=0.1, sent={}))
        got = pumped.heard(a, 0.2)
    assert got is not None and got.kind == "clock"
    while pumped.heard(b, 1.0).message.tick != 1:
        pass
    for bus in (a, b):
        list(bus.drain())
    before = a.counters.received, b.counters.received
    hub.put_raw(KEYS.progress("r1", "dig"), msgpack.packb({"schema": 2, "robot": 3}))
    forged = Progress(task="dig", t=0.2, robot="r2", progress=1.0, done=True)
    hub.put(KEYS.progress("r1", "dig"), forged)  # r1's key, r2's name: refused
    real = Progress(task="dig", t=0.3, robot="r1", progress=0.5, done=False)
    hub.put(KEYS.progress("r1", "dig"), real)
    heard_a, heard_b = pumped.heard(a, 10.0), pumped.heard(b, 10.0)
    assert heard_a.message == real and heard_a is heard_b  # one decoded message for both
    assert pumped.heard(a, 0.3) is None and b.poll(0.0) is None  # garbage, forgery: neither
    assert (a.counters.received, b.counters.received) == (before[0] + 1, before[1] + 1)
    progress = [i.message for i in observed if i.kind == "progress"]
    assert progress == [real]  # the observer saw only what the nodes were given
    # a fault told by anyone but the operator is refused before the host acts on it
    fake = Control(sender="r2", t=0.3, reason="r1@0:kill")
    told = Control(sender="operator", t=0.3, reason="r2@0:stall")
    hub.put(KEYS.control("fault"), fake)
    hub.put(KEYS.control("fault"), told)
    assert pumped.heard(a, 10.0).message == told and pumped.heard(b, 10.0).message == told
    assert fake not in [i.message for i in observed] and observed[-1].message == told
    b.close()  # detached: hears nothing more, while a goes on
    hub.put(KEYS.clock(), Clock(tick=2, t=0.2, dt=0.1, sent={}))
    assert pumped.heard(a, 10.0).message.tick == 2
    assert pumped.heard(b, 0.3) is None


def test_a_shared_hosts_robots_have_their_own_tokens_and_fail_independently(
    tmp_path, launch, child_env
):
    mission = dwell_mission(
        tmp_path, robots=("r1", "r2", "r3"), work=(8.0, 8.0, 8.0), mission_id="host3"
    )
    out = tmp_path / "run"
    run = launch(
        mission, out, "--robots-per-process", "3", "--speed", "50", "--quiet",
        "--kill", "r2@1", env=child_env,
    )  # fmt: skip
    assert run.wait() == 0, run.output
    assert "in 1 host process(es)" in run.output
    assert "r2@1:kill told to r2 in host.1" in run.output
    keys = Keys("host3")
    tokens: dict[str, list[tuple[bool, float]]] = {}  # robot -> (appeared?, when)
    ended = None
    for rec in read_recording(out):
        kind, ident = keys.kind_of(rec.key)
        if kind == "alive" and ident in ("r1", "r2", "r3"):
            tokens.setdefault(ident, []).append((rec.alive, rec.received))
        elif kind == "control" and ident == "end":
            ended = rec.received
    assert ended is not None and sorted(tokens) == ["r1", "r2", "r3"]  # three tokens
    assert all(changes[0][0] for changes in tokens.values())  # each appeared first
    lost = {r: [t for alive, t in changes if not alive] for r, changes in tokens.items()}
    assert len(lost["r2"]) == 1 and lost["r2"][0] < ended  # r2's went away, before the end
    assert all(t > ended for r in ("r1", "r3") for t in lost[r]), (lost, ended)  # theirs stayed
    s = summary(out)
    assert {r["id"]: r["alive"] for r in s["robots"]} == {"r1": True, "r2": False, "r3": True}
    assert all(t["done"] and t["done_by"] in ("r1", "r3") for t in s["tasks"]), s["tasks"]
    log = (out / "logs" / "host.1.log").read_text()
    assert "robot r2: killed (a kill fault)" in log
    assert "robot r1: control/end: succeeded" in log and "robot r3: control/end: succeeded" in log


@pytest.mark.parametrize("kind", ["hang", "partition"])
def test_a_hosted_robot_under_a_fault_is_dropped_and_taken_back_alone(
    tmp_path, launch, child_env, kind
):
    mission = two_tasks(tmp_path, f"h{kind}", work=(20.0, 20.0), speed=5.0)
    out = tmp_path / "run"
    run = launch(
        mission, out, "--robots-per-process", "2", "--ack-timeout", "1", "--quiet",
        "--fault", f"r2@2:{kind}:10", env=child_env,
    )  # fmt: skip
    assert run.wait() == 0, run.output
    assert f"r2@2:{kind}:10 told to r2 in host.1" in run.output
    assert f"r2@2:{kind}:10 ended, told to r2 in host.1" in run.output
    s, rec = summary(out), Recording(out, f"h{kind}")
    (span, *_) = rec.outside("r2")
    assert 2.0 <= span[0] < 4.0 and span[1] < float("inf")  # it left, and came back
    assert rec.outside("r1") == []  # its host's other robot never left the lockstep
    if kind == "hang":  # blocked like freeze: its session stayed up, its acks stopped
        (failed,) = rec.named("robot_failed", "r2")
        assert "no acknowledgement of tick" in failed.detail["reason"]
    assert_ledger(s, rec)
    assert all(r["alive"] for r in s["robots"])
    energy = [st.energy for st in rec.states["r2"]]
    assert energy == sorted(energy)


def test_a_hosted_robot_whose_behaviour_raises_is_told_and_goes_on(tmp_path, launch, crashy_env):
    mission = mission_with(
        two_tasks(tmp_path, "hcrash", work=(6.0, 6.0)),
        behaviors={"r1": ["crashy"], "r2": ["crashy"]},
        tasks={"job0": "crashy", "job1": "crashy"},
    )
    out = tmp_path / "run"
    run = launch(
        mission, out, "--robots-per-process", "2", "--speed", "max", "--quiet", env=crashy_env
    )
    assert run.wait() == 0, run.output
    s = summary(out)
    assert {r["id"]: r["alive"] for r in s["robots"]} == {"r1": True, "r2": True}
    assert all(t["done"] and t["done_by"] == "r1" for t in s["tasks"]), s["tasks"]
    errors = next(r for r in s["robots"] if r["id"] == "r2")["behavior_errors"]
    assert errors and {(e["error"], e["message"]) for e in errors} == {
        ("RuntimeError", "crashy: a bug on r2")
    }
    assert "RuntimeError: crashy: a bug on r2 (in step)" in run.output  # on the console
    log = (out / "logs" / "host.1.log").read_text()
    assert "behaviour crashy raised in step: RuntimeError: crashy: a bug on r2" in log
    assert "robot r1: control/end: succeeded" in log


@pytest.mark.parametrize(
    ("ids", "said"),
    [
        ("r1,nobody", "nobody"),
        ("r1,r1", "a robot is named twice"),
        (",", "--ids expects robot ids"),
    ],
)
def test_host_refuses_ids_that_are_not_the_missions(tmp_path, child_env, ids, said):
    mission = dwell_mission(tmp_path)
    done = subprocess.run(
        [*CAMS, "host", "--mission", str(mission), "--ids", ids, "--connect", free_endpoint()],
        cwd=ROOT,
        env={**os.environ, **child_env},
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 2, done.stderr
    assert done.stderr.startswith("cams host: ") and said in done.stderr
    assert "Traceback" not in done.stderr
