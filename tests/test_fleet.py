"""Robots out of service and back (issue 29, item 3): ``cams fleet decommission ROBOT
[--reassign | --finish]`` and ``cams fleet recommission ROBOT``, by hand and in one open
lockstep mission of real robot processes over real zenoh."""

import pytest
from conftest import summary
from test_dispatch import MISSION, tasks_file
from test_operations import Watch

from cams.cli import EXIT_INVALID, EXIT_OK, main
from cams.config.mission import load_mission
from cams.net.messages import Control
from cams.runtime.ledger import RobotEntry, TaskLedger
from cams.runtime.stranded import stranded

ROBOTS = ("r1", "r2")
NEAR = '[[tasks]]\nid = "near"\nbehavior = "path_planner"\ngoal = [6.0, 6.0, 0.0]\n'


@pytest.fixture
def ops(tmp_path):
    path = tmp_path / "ops.toml"
    path.write_text(MISSION)
    return path


def test_robots_out_of_service_strand_no_task(ops):
    """The operator took them out and may take them back: the mission waits (or is ended)."""
    mission = load_mission(ops)
    ledger = TaskLedger(mission)
    robots = {r: RobotEntry(r, alive=True, member=True, retired="reassign") for r in ROBOTS}
    assert stranded(mission, robots, ledger, 1000.0) is None
    robots["r1"].member = robots["r2"].member = False  # lost: stranded after the grace
    robots["r1"].lost_at = robots["r2"].lost_at = 20.0
    assert stranded(mission, robots, ledger, 50.0).startswith("stranded tasks far")


def test_the_cli_refuses_an_unknown_robot_before_sending(ops, capsys):
    assert main(["fleet", "decommission", "r9", "--mission", str(ops)]) == EXIT_INVALID
    assert "cams fleet decommission: mission ops has no robot 'r9'" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["fleet", "decommission", "r1", "--reassign", "--finish", "--mission", str(ops)])


def operator(*args, endpoint, code=EXIT_OK):
    assert main([*args, "--connect", endpoint, "--join-timeout", "60"]) == code, args


@pytest.mark.slow
def test_decommission_reassign_finish_and_recommission(tmp_path, ops, launch, capsys):
    """The holder of ``far`` decommissioned (reassign): its teammate takes far over, and
    it claims nothing while out of service. The teammate decommissioned with --finish:
    it finishes far, then claims nothing. ``near`` added; the first recommissioned takes
    it and does it. A second decommission, a forged one and one of a robot in service
    are refused."""
    out = tmp_path / "run"
    run = launch(ops, out, "--quiet")
    ep = run.endpoint
    w = Watch(ep)
    mission = ["--mission", str(ops)]
    try:

        def on_far(r):
            return sum(s.task == "far" for s in w.states[r])

        w.until(lambda: max(on_far(r) for r in ROBOTS) >= 40, "4 s on far")
        first = max(ROBOTS, key=on_far)
        second = "r2" if first == "r1" else "r1"
        operator("fleet", "decommission", first, *mission, endpoint=ep)
        w.until(lambda: w.event(second, "takeover"), "the teammate takes far over")
        out1 = w.event(first, "decommissioned")
        assert out1.detail == {"by": "operator", "mode": "reassign", "held": "far"}
        capsys.readouterr()
        operator("fleet", "decommission", first, *mission, endpoint=ep, code=EXIT_INVALID)
        assert capsys.readouterr().err == (
            f"cams fleet decommission: refused: control/decommission: robot {first!r} "
            "is out of service (reassign) already\n"
        )
        operator("fleet", "recommission", second, *mission, endpoint=ep, code=EXIT_INVALID)
        assert "is in service already" in capsys.readouterr().err
        forged = Control(sender=second, t=0.0, reason="", robot=second, ref="forged")
        w.bus.put(w.bus.keys.control("decommission"), forged)  # not the operator's: dropped

        w.until(lambda: on_far(second) >= 40, "the teammate 4 s on far")
        operator("fleet", "decommission", second, "--finish", *mission, endpoint=ep)
        w.until(lambda: w.event(second, "finished"), "the teammate finishes far", limit=300.0)
        finished = w.event(second, "finished")
        assert finished.task == "far"
        out2 = w.event(second, "decommissioned")
        assert out2.detail["mode"] == "finish" and out2.t < finished.t

        added = tasks_file(tmp_path, "near", NEAR)
        operator("task", "add", "--file", str(added), *mission, endpoint=ep)
        w.until(lambda: w.event(first, "tasks_added"), "the robots learn near")
        operator("fleet", "recommission", first, *mission, endpoint=ep)
        w.until(lambda: w.event(first, "recommissioned"), "recommissioned")
        back = w.event(first, "recommissioned")
        w.until(
            lambda: any(e.task == "near" for e in w.events[first] if e.event == "finished"),
            "near done",
            limit=300.0,
        )
        operator("mission", "end", *mission, endpoint=ep)
        assert run.wait() == 0, run.output
    finally:
        w.bus.close()
    # out of service: no task in any state between its decommission and its recommission
    assert not any(s.task for s in w.after(first, out1.t + 0.1) if s.t < back.t)
    assert not any(s.task for s in w.after(second, finished.t + 0.1))  # after --finish
    tasks = {t["id"]: t for t in summary(out)["tasks"]}
    assert tasks["far"]["done_by"] == second and tasks["far"]["holders"] == [first, second]
    assert tasks["near"]["done_by"] == first and tasks["near"]["holders"] == [first]
    assert summary(out)["messages"]["dropped_unauthorized"] >= 3  # 2 refused, 1 forged
