"""Every shipped mission runs end to end on defaults and succeeds, its robots never touching."""

import json
from pathlib import Path

import pytest
from pairwise import assert_no_contact

from cams.config.mission import load_mission
from cams.tools.fleet import fleet_mission

ROOT = Path(__file__).resolve().parent.parent
MISSIONS = sorted((ROOT / "missions").glob("*.toml"))


@pytest.mark.slow
@pytest.mark.timeout(900)  # mars-site-prep simulates about half an hour
@pytest.mark.parametrize("mission", MISSIONS, ids=lambda p: p.stem)
def test_shipped_mission_succeeds(tmp_path, launch, mission):
    hosts = []
    if mission.stem.startswith("fleet-"):  # the quick form: the same generator, 8 robots
        robots = int(mission.stem.split("-")[1])
        assert mission.read_text() == fleet_mission(robots)  # the shipped file is generated
        mission = tmp_path / "fleet-8.toml"
        mission.write_text(fleet_mission(8))
        hosts = ["--robots-per-process", "4"]  # as a fleet would run: shared hosts
    wall = load_mission(mission).file.mission.clock == "wall"  # paced by its own clock
    pace = [] if wall else ["--speed", "max"]
    run = launch(mission, tmp_path / "run", *pace, "--quiet", "--report", *hosts)
    code = run.wait(timeout=900)
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert code == 0, run.output
    assert summary["result"] == "succeeded", run.output
    assert all(t["done"] and t["done_by"] for t in summary["tasks"])
    assert summary["sim_time"] < load_mission(mission).file.mission.time_limit
    assert (tmp_path / "run" / "report" / "index.html").is_file()
    assert_no_contact(tmp_path / "run", mission)  # robots are solid: checked pair by pair
