"""Routers apart from mission control, and bounded waits (issue 13, parts 1 and 4).

Every process here is real and talks over real zenoh on 127.0.0.1.
"""

import os
import subprocess

import pytest
from conftest import CAMS, ROOT, dwell_mission

from cams.net.bus import free_endpoint


@pytest.mark.parametrize(
    ("command", "who"),
    [(["robot", "--id", "r1"], "cams robot r1"), (["control", "--mode", "client"], "cams control")],
)
def test_no_reachable_router_exits_1_naming_the_endpoints(tmp_path, child_env, command, who):
    """Nobody listens on either endpoint: the process says where it tried, and gives up."""
    mission = dwell_mission(tmp_path)
    first, second = free_endpoint(), free_endpoint()  # free now: nobody listens there
    done = subprocess.run(
        [*CAMS, command[0], "--mission", str(mission), *command[1:]]
        + ["--connect", first, "--connect", second, "--join-timeout", "3"]
        + (["--out", str(tmp_path / "run")] if command[0] == "control" else []),
        capture_output=True,
        text=True,
        cwd=ROOT,
        env={**os.environ, **child_env},
        timeout=300,  # a hang guard for a loaded machine, not a speed target
    )
    assert done.returncode == 1, done.stdout + done.stderr
    assert "Traceback" not in done.stderr
    line = done.stderr.strip()
    assert "\n" not in line
    assert line.startswith(f"{who}: could not join {first}, {second} within 3 s"), line
    # it said where it was going before it waited, not only after
    assert f"joining {first}, {second} as zenoh client (giving up after 3 s)" in done.stdout
