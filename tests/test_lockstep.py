"""A real robot process in lockstep: what it knows at a tick never depends on arrival order.

The test plays mission control (the clock) and a teammate on a real zenoh bus;
the robot is a real ``cams robot`` process.
"""

import os
import subprocess
import sys
import time

import msgspec
import pytest
from conftest import ROOT, dwell_mission, our_processes

from cams.net.bus import CONTROL_ID, Bus, BusConfig, Keys, free_endpoint
from cams.net.messages import Activity, Clock, Control, State

pytestmark = pytest.mark.slow
CAMS = [sys.executable, "-m", "cams.cli"]
DT = 0.1
CLAIM_TICK = 10  # the teammate claims the task at the start of this tick (t = 0.9 s)
EARLY = 3  # ticks ahead of its own that the early claim is sent
TICKS = 20
WAIT = 120.0  # wall seconds to wait for one message (a loaded machine is slow)
JOIN_WAIT = 600.0  # for the robot process to start and join


def heard(hub, robot, log, wait):
    """The next message from the robot; fails when its process ends or after ``wait`` s."""
    deadline = time.monotonic() + wait
    while time.monotonic() < deadline:
        got = hub.poll(1.0)
        if got is not None:
            return got
        assert robot.poll() is None, f"r1 exited ({robot.returncode}): {log.read_text()}"
    raise AssertionError(f"nothing from r1 within {wait:g} s: {log.read_text()}")


def drive_robot(mission, env, claim_arrives_early, log):
    """Tick robot r1 TICKS times; teammate r2 claims job0 as of tick CLAIM_TICK's start.

    With ``claim_arrives_early`` the claim reaches r1 before tick CLAIM_TICK's clock
    (zenoh keeps order per key only, so a fast teammate's message can overtake the
    clock): it is sent EARLY ticks ahead, so it has had that many round trips to
    get there; otherwise only after r1 acknowledged tick CLAIM_TICK. Returns r1's activity
    and state messages as dicts per kind, without the ``received`` counter (which
    counts arrivals so far and so depends on timing by design).
    """
    keys, ep = Keys("lockstep"), free_endpoint()
    with log.open("w") as out:
        robot = subprocess.Popen(
            [*CAMS, "robot", "--mission", str(mission), "--id", "r1", "--connect", ep],
            stdout=out,
            stderr=subprocess.STDOUT,
            env={**os.environ, **env},
            cwd=ROOT,
        )
    said = {"activity": [], "state": []}  # zenoh keeps order per key only
    try:
        with Bus(keys, BusConfig(mode="router", listen=(ep,))) as hub:
            hub.subscribe(keys.activity("r1"))
            hub.subscribe(keys.state("r1"))
            hub.watch_liveliness(keys.alive("r1"))
            hub.token(keys.alive(CONTROL_ID))
            got = heard(hub, robot, log, JOIN_WAIT)
            assert got.alive, f"r1 left: {log.read_text()}"
            claim = Activity(
                robot="r2",
                t=round((CLAIM_TICK - 1) * DT, 9),
                task="job0",
                behavior="dwell",
                progress=0.0,
                motivation={"job0": 1.0},
                n=1,  # r2's first team message
            )
            team_sent = 0
            for tick in range(1, TICKS + 1):
                if claim_arrives_early and tick == CLAIM_TICK - EARLY:
                    hub.put(keys.activity("r2"), claim)
                sent = {"r1": team_sent, "r2": int(tick > CLAIM_TICK)}
                hub.put(keys.clock(), Clock(tick=tick, t=round(tick * DT, 9), dt=DT, sent=sent))
                while True:  # r1's messages of this tick, up to its acknowledgement
                    got = heard(hub, robot, log, WAIT)
                    if got.message is None:
                        continue
                    said[got.kind].append(msgspec.to_builtins(got.message))
                    said[got.kind][-1].pop("received", None)
                    if isinstance(got.message, State) and got.message.tick == tick:
                        team_sent = got.message.team_sent
                        break
                if not claim_arrives_early and tick == CLAIM_TICK:
                    hub.put(keys.activity("r2"), claim)
            hub.put(keys.control("end"), Control(sender=CONTROL_ID, t=TICKS * DT, reason="test"))
            robot.wait(WAIT)
    finally:
        if robot.poll() is None:
            robot.kill()
            robot.wait()
        assert our_processes(str(mission)) == []
    return said


def test_a_teammate_message_counts_from_the_next_tick_however_early_it_arrives(tmp_path, child_env):
    """A claim stamped with the start of tick k is tick k's own: r1 takes it in at k+1.

    The fault is the arrival order: the claim overtaking the clock tick it was made
    in. Oracle: the same robot fed the same messages in the in-order arrival.
    """
    mission = dwell_mission(
        tmp_path,
        mission_id="lockstep",
        robot_extra={"r1": "[robots.alliance.dwell]\ntheta = 100.0\n"},  # r1 stays idle
    )
    early = drive_robot(mission, child_env, True, tmp_path / "early.log")
    in_order = drive_robot(mission, child_env, False, tmp_path / "in_order.log")
    assert early == in_order
    # not vacuous: r1 heard the claim (its motivation reset), and broadcast at its instant
    claimed = (CLAIM_TICK - 1) * DT
    at = [a["motivation"]["job0"] for a in early["activity"] if a["t"] <= claimed + 1e-6]
    after = [a["motivation"]["job0"] for a in early["activity"] if a["t"] > claimed + 1e-6]
    assert at[-1] > 0.0  # r1's broadcast as of the claim's own instant: not heard yet
    assert early["activity"][len(at) - 1]["t"] == pytest.approx(claimed)
    assert len(early["state"]) == TICKS
    assert min(after) < at[-1]  # heard at the next tick: r1's motivation was reset
