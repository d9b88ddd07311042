"""Exit codes as the README gives them: 0 success, 1 the mission failed or timed out.

``cams robot`` and ``cams host`` started by hand (as on a robot's own machine)
end with the mission's result, not just with whether control ended them.
"""

import pytest
from conftest import dwell_mission

from cams.net.bus import free_endpoint


@pytest.mark.parametrize("work, code", [(1.0, 0), (80.0, 1)], ids=["succeeded", "timeout"])
def test_robot_and_host_processes_exit_with_the_missions_result(tmp_path, processes, work, code):
    robots = ("r1", "r2", "r3")
    mission = dwell_mission(tmp_path, robots=robots, work=(work,), time_limit=6.0)
    ep = free_endpoint()
    control = processes.start(
        "control", "control", "--mission", str(mission), "--out", str(tmp_path / "run"),
        "--listen", ep,
    )  # fmt: skip
    alone = processes.start("r1", "robot", "--mission", str(mission), "--id", "r1", "--connect", ep)
    host = processes.start(
        "host", "host", "--mission", str(mission), "--ids", "r2,r3", "--connect", ep
    )
    assert control.wait(120) == code, processes.log("control")
    assert alone.wait(60) == code, processes.log("r1")
    assert host.wait(60) == code, processes.log("host")
    said = processes.log("r1")
    assert ("control/end: succeeded" if code == 0 else "control/end: timeout") in said
