"""A behaviour's faults explain themselves: a child gone before joining, idle robots refused."""

import os
import time

import pytest
from conftest import dwell_mission, plugin_env, summary

from cams.config.mission import load_mission
from cams.config.schema import ValidationError
from cams.net.record import read_meta

FAULTY = '''
from cams.behavior import Behavior


class BrokenSetup(Behavior):
    """Raises in setup: its robot's process ends before it joins."""

    name = "broken_setup"

    def setup(self, robot):
        raise RuntimeError("broken_setup: no tool attached")
'''


@pytest.fixture(scope="module")
def faulty_env(tmp_path_factory, plugin_path):
    """Child environment with the dwell plug-in and the faulty behaviours."""
    root = tmp_path_factory.mktemp("faulty")
    entries = {"broken_setup": "cams_test_faulty:BrokenSetup"}
    return plugin_env(root, "cams_test_faulty", FAULTY, entries, plugin_path)


def _extra_task(path, behavior):
    """Add one task of ``behavior`` to a dwell mission, and that behaviour to robot r2."""
    text = path.read_text().replace(
        'id = "r2"\nmodel = "atrv-mini"\nstart = [2.0, 1.0, 0.0]\nbehaviors = ["dwell"]',
        f'id = "r2"\nmodel = "atrv-mini"\nstart = [2.0, 1.0, 0.0]\nbehaviors = ["{behavior}"]',
    )
    assert behavior in text
    path.write_text(text + f'\n[[tasks]]\nid = "odd"\nbehavior = "{behavior}"\n')
    return path


def test_a_child_gone_before_joining_ends_the_wait_at_once(tmp_path, launch, faulty_env):
    mission = _extra_task(dwell_mission(tmp_path), "broken_setup")
    out = tmp_path / "run"
    run = launch(mission, out, "--quiet", env=faulty_env)
    said, heard = "", None
    for line in run.proc.stdout:  # the launcher's lines as they come, to its end
        said += line
        if heard is None and "before joining" in line:
            heard = time.time()
    code = run.wait()
    assert code == 1 and heard is not None, said
    log = out / "logs" / "r2.log"
    exited = os.stat(log).st_mtime  # the child's last word: its traceback
    # the target is 2 s; the join timeout it replaces is 60 s
    assert heard - exited < 20.0, (heard - exited, run.output)
    assert "cams run: robot r2 exited with code 1 before joining; the last lines of its log" in said
    assert "RuntimeError: broken_setup: no tool attached" in said, said  # the log tail, shown
    assert "did not join" not in run.output
    if (out / "meta.json").is_file():  # control may not have begun its recording yet
        meta = read_meta(out)
        assert meta["reason"] == "robot r2 exited with code 1 before joining"
        assert "joined" not in meta and summary(out)["result"] == "failed"


def _idle_mission(tmp_path, spare):
    """Two robots: r2 lists only survey, and every task is a dwell."""
    extra = {"r2": "spare = true\n"} if spare else None
    head, r2 = (
        dwell_mission(tmp_path, work=(1.0,), robot_extra=extra).read_text().split('id = "r2"')
    )
    r2 = r2.replace('behaviors = ["dwell"]', 'behaviors = ["survey"]', 1)
    path = tmp_path / "dwell.toml"
    path.write_text(f'{head}id = "r2"{r2}')
    return path


def test_a_robot_with_nothing_to_do_is_refused_unless_a_spare(tmp_path):
    with pytest.raises(ValidationError) as err:
        load_mission(_idle_mission(tmp_path, spare=False))
    assert err.value.problems == [
        f"{tmp_path / 'dwell.toml'}: robots[1].behaviors: robot 'r2' can do none of the tasks "
        "(its behaviours: survey; the tasks': dwell): give it a task it can do, or write "
        "'spare = true' for an idle spare"
    ]
    (tmp_path / "spare").mkdir()
    assert load_mission(_idle_mission(tmp_path / "spare", spare=True)).robot("r2").spare


def test_a_spare_stands_by_while_the_team_works(tmp_path, launch, child_env):
    out = tmp_path / "run"
    run = launch(_idle_mission(tmp_path, spare=True), out, "--quiet", env=child_env)
    assert run.wait() == 0, run.output
    s = summary(out)
    assert [(t["id"], t["done_by"]) for t in s["tasks"]] == [("job0", "r1")]
    spare = next(r for r in s["robots"] if r["id"] == "r2")
    assert spare["alive"] and spare["distance"] == 0.0
