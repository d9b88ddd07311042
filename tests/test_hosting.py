"""``--robots-per-process auto`` (issue 36): the layout chosen for the fleet and the machine.

The choice is printed, recorded in meta.json and overridable; a plug-in that asks
for a process of its own gets it; a robot killed in a host chosen by ``auto``
fails alone.
"""

import json
import math
import os

import pytest
from conftest import ROOT, dwell_mission, plugin_env, summary
from test_robot_faults import mission_with

from cams.cli import main
from cams.config.mission import load_mission
from cams.runtime.hosting import ALONE_UP_TO, choose, cores

LONELY = '''
"""dwell, in a process of its own: a plug-in that may block its host."""
from cams_test_dwell import Dwell


class Lonely(Dwell):
    name = "lonely"
    own_process = True
'''


@pytest.fixture(scope="module")
def lonely_env(tmp_path_factory, plugin_path):
    """Child environment with the dwell plug-in and ``lonely``, which asks for its own process."""
    root = tmp_path_factory.mktemp("lonely")
    return plugin_env(
        root, "cams_test_lonely", LONELY, {"lonely": "cams_test_lonely:Lonely"}, plugin_path
    )


def team(tmp_path, n, **kw):
    return load_mission(dwell_mission(tmp_path, robots=[f"r{i}" for i in range(1, n + 1)], **kw))


def test_fixed_layouts_stay_as_they_were(tmp_path, plugin_path):
    mission = team(tmp_path, 7)
    assert choose(mission, "1").processes == {f"r{i}": [f"r{i}"] for i in range(1, 8)}
    hosts = choose(mission, "3").processes
    assert hosts == {
        "host.1": ["r1", "r2", "r3"],
        "host.2": ["r4", "r5", "r6"],
        "host.3": ["r7"],
    }
    with pytest.raises(ValueError, match="auto or a number >= 1"):
        choose(mission, "0")


@pytest.mark.parametrize("ncores", [1, 2, 4])
def test_auto_a_process_a_robot_for_a_small_team_a_host_a_core_for_a_big_one(
    tmp_path, plugin_path, ncores
):
    small = team(tmp_path, ALONE_UP_TO * ncores, mission_id="small")
    assert all(len(ids) == 1 for ids in choose(small, ncores=ncores).processes.values())
    n = 5 * ncores + 1
    big = choose(team(tmp_path, n, mission_id="big"), ncores=ncores)
    assert len(big.processes) == ncores and all(name.startswith("host.") for name in big.processes)
    sizes = [len(ids) for ids in big.processes.values()]
    assert sum(sizes) == n and max(sizes) == math.ceil(n / ncores)
    assert big.asked == "auto" and f"on {ncores} core(s)" in big.why


def test_auto_on_the_field_clock_keeps_a_process_a_robot(tmp_path, plugin_path):
    mission = team(tmp_path, 20, clock="wall", speed=1.0)
    chosen = choose(mission, ncores=1)
    assert len(chosen.processes) == 20 and "field clock" in chosen.why


def test_auto_gives_a_plugin_that_asks_its_own_process(tmp_path, lonely_env, monkeypatch):
    path = dwell_mission(tmp_path, robots=[f"r{i}" for i in range(1, 8)])
    mission_with(path, behaviors={"r2": ["lonely", "dwell"]}, tasks={})
    monkeypatch.syspath_prepend(lonely_env["PYTHONPATH"].split(os.pathsep)[0])
    chosen = choose(load_mission(path), ncores=1)
    assert chosen.processes["r2"] == ["r2"]
    assert chosen.processes["host.1"] == ["r1", "r3", "r4", "r5", "r6", "r7"]
    assert "1 robot(s) alone as their plug-ins ask" in chosen.why


def test_a_big_team_under_auto_is_hosted_the_lonely_robot_alone_a_killed_one_fails_alone(
    tmp_path, launch, lonely_env
):
    n = ALONE_UP_TO * cores() + 2  # the shared robots outnumber what runs a process each
    path = dwell_mission(
        tmp_path, robots=[f"r{i}" for i in range(1, n + 1)], work=(6.0, 6.0, 6.0), speed=50.0
    )
    mission_with(path, behaviors={"r1": ["lonely", "dwell"]}, tasks={"job0": "lonely"})
    out = tmp_path / "run"
    run = launch(path, out, "--quiet", "--kill", "r3@1", env=lonely_env)
    assert run.wait() == 0, run.output
    assert "(--robots-per-process auto:" in run.output.splitlines()[0]
    processes = json.loads((out / "meta.json").read_text())["processes"]
    assert processes["robots_per_process"] == "auto"
    layout = processes["processes"]
    assert layout["r1"] == ["r1"]
    hosts = {name: ids for name, ids in layout.items() if name.startswith("host.")}
    assert len(hosts) == cores() and sorted(sum(hosts.values(), [])) == sorted(
        f"r{i}" for i in range(2, n + 1)
    )
    assert (out / "logs" / "r1.log").exists() and (out / "logs" / "host.1.log").exists()
    host = next(name for name, ids in hosts.items() if "r3" in ids)
    assert f"r3@1:kill told to r3 in {host}" in run.output
    s = summary(out)
    assert {r["id"]: r["alive"] for r in s["robots"]} == {f"r{i}": i != 3 for i in range(1, n + 1)}
    assert all(t["done"] for t in s["tasks"]), s["tasks"]
    assert s["tasks"][0]["done_by"] == "r1"  # only r1 can do the lonely one


@pytest.mark.parametrize("given", ["0", "many", "-2"])
def test_a_bad_robots_per_process_is_refused_by_name(given, capsys):
    with pytest.raises(SystemExit) as ended:
        main(["run", str(ROOT / "missions" / "quickstart.toml"), "--robots-per-process", given])
    assert ended.value.code == 2
    err = capsys.readouterr().err
    assert "--robots-per-process" in err and given in err and "Traceback" not in err
