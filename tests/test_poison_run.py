"""Issue 11 end to end: a plain zenoh client poisons a quickstart run; nothing changes."""

import subprocess
import sys
import time
from pathlib import Path

import pytest
from conftest import our_processes, summary
from poison import huge, poison

from cams.config.mission import load_mission
from cams.net.bus import Bus, BusConfig, Inbound, Keys
from cams.net.messages import MalformedMessage, decode
from cams.net.record import read_recording
from cams.runtime.sanity import Sense
from cams.tools.run import load_run

ROOT = Path(__file__).resolve().parent.parent
QUICKSTART = ROOT / "missions" / "quickstart.toml"
CAMS = [sys.executable, "-m", "cams.cli"]


def test_every_poison_message_is_refused_by_the_codec_or_makes_no_sense():
    mission = load_mission(QUICKSTART)
    sense = Sense(mission, (64, 64))
    keys = Keys(mission.id)
    for key, payload in [*poison(), huge()]:
        kind, _ = keys.kind_of(key)
        try:
            message = decode(kind, payload)
        except MalformedMessage:
            continue
        why = sense.nonsense(Inbound(key, kind, None, message, 0.0), after=5)
        assert why is not None, (key, message)


@pytest.mark.slow
def test_poisoned_quickstart_run_ends_as_an_undisturbed_one(tmp_path, launch, quickstart_run):
    out = tmp_path / "poisoned"
    run = launch(QUICKSTART, out, "--speed", "max")
    bad = poison()
    rounds = 0
    keys = Keys("quickstart")
    with Bus(keys, BusConfig(mode="client", connect=(run.endpoint,))) as bus:
        bus.subscribe(keys.clock())
        _await_tick(bus, 5)  # so an old tick is old for every robot
        bus.put_raw(*huge())
        while run.proc.poll() is None and rounds < 300:
            for key, payload in bad:
                bus.put_raw(key, payload)
            rounds += 1
            time.sleep(0.02)  # spread the poison over the whole run
    assert rounds > 10, "the run ended before the poison was spread over it"
    assert run.wait(timeout=600) == 0, run.output
    assert our_processes(str(QUICKSTART)) == []
    clean, poisoned = summary(quickstart_run[0]), summary(out)
    assert poisoned["result"] == clean["result"] == "succeeded"
    assert poisoned["sim_time"] == clean["sim_time"]
    for a, b in zip(clean["tasks"], poisoned["tasks"], strict=True):
        assert (a["id"], a["done_by"], a["holders"], a["finished"]) == (
            b["id"],
            b["done_by"],
            b["holders"],
            b["finished"],
        )
    for a, b in zip(clean["robots"], poisoned["robots"], strict=True):
        assert b["alive"] and a["id"] == b["id"]
        # a small nondeterminism in distances is known and being looked at elsewhere
        assert b["distance"] == pytest.approx(a["distance"], rel=1e-3)
    assert clean["messages"]["dropped_malformed"] == 0
    dropped = (
        poisoned["messages"]["dropped_malformed"] + poisoned["messages"]["dropped_unauthorized"]
    )
    assert dropped >= len(poison())
    out = tmp_path / "poisoned"
    control_log = (out / "logs" / "control.log").read_text()
    state = "dropped a malformed message on cams/quickstart/robot/scout1/state"
    assert control_log.count(state) == 1  # three poisons there: logged once, then counted
    assert "sender 'ghost' is not a robot of the mission" in control_log
    assert "task 'nope' is not in the mission" in control_log
    for robot in ("scout1", "scout2", "hauler1"):
        text = (out / "logs" / f"{robot}.log").read_text()
        assert "Traceback" not in text
        assert text.count("dropped a malformed message on cams/quickstart/clock") == 1
    payloads = {p for _, p in poison()}
    assert any(r.payload in payloads for r in read_recording(out)), "poison is recorded too"
    # replay and report read the poisoned recording, show the poison as such and go on
    replay = subprocess.run(
        [*CAMS, "replay", str(out)], capture_output=True, text=True, timeout=600
    )
    assert replay.returncode == 0 and "Traceback" not in replay.stderr, replay.stderr
    assert "MALFORMED" in replay.stdout
    report = subprocess.run(
        [*CAMS, "report", str(out)], capture_output=True, text=True, timeout=600
    )
    assert report.returncode == 0, report.stdout + report.stderr
    assert load_run(out).malformed >= len(poison())


def _await_tick(bus, tick, timeout=300.0):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        got = bus.poll(deadline - time.monotonic())
        if got is not None and got.kind == "clock" and got.message.tick >= tick:
            return
    raise AssertionError(f"no clock tick {tick} within {timeout} s")
