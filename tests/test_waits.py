"""No process waits on the network without a line saying for what and how long (issue 33)."""

import re

from conftest import dwell_mission

from cams.net.bus import free_endpoint


def test_control_waiting_for_its_robots_says_whom_and_how_long(tmp_path, processes):
    mission = dwell_mission(tmp_path, robots=("r1", "r2"))
    control = processes.start(
        "control", "control", "--mission", str(mission), "--out", str(tmp_path / "run"),
        "--listen", free_endpoint(), "--join-timeout", "13",
    )  # fmt: skip
    assert control.wait(120) == 1
    log = processes.log("control")
    said = re.findall(r"waiting for (r1, r2) to join: (\d+) s of 13", log)
    assert [who for who, _ in said] == ["r1, r2", "r1, r2"], log  # at 2 s, then 10 s later
    first, second = (int(s) for _, s in said)
    assert 2 <= first <= 3 and second - first >= 10, log
    assert "robots did not join within 13 s: r1, r2" in log


def test_a_tick_waiting_for_a_frozen_robot_says_so_before_it_gives_up(tmp_path, launch, child_env):
    # the clock stands while it waits, so the freeze lasts until --ack-timeout drops r2
    mission = dwell_mission(tmp_path, robots=("r1", "r2"), work=(6.0, 6.0), speed=20.0)
    out = tmp_path / "run"
    run = launch(
        mission, out, "--quiet", "--ack-timeout", "8", "--fault", "r2@1:freeze:5", env=child_env
    )
    assert run.wait() == 0, run.output
    log = (out / "logs" / "control.log").read_text()
    said = re.findall(r"tick \d+ \(t=[\d.]+ s\) waits for r2: (\d+) s of 8 \(--ack-timeout\)", log)
    assert said and 2 <= int(said[0]) <= 3, log  # said once the wait lasted 2 s
    assert log.index("waits for r2") < log.index("no acknowledgement of tick")  # then dropped
