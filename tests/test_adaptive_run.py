"""L-ALLIANCE over real processes and real zenoh (issue 15): ``cams run`` end to end.

- 9 robots and a task longer than its ``phi`` whose progress restarts on a
  takeover (the ``batch`` plug-in below, like a one-load haul): adaptive on
  succeeds with the task handed over at most once; adaptive off livelocks.
- ``stall`` and ``slow:FACTOR`` faults on the holder of a drive (``path_planner``).
- ``--learn FILE`` round trip: a second run's phi uses what the first learnt.
"""

import json
import os
import subprocess
import sys
import textwrap

import pytest
from conftest import summary

from cams.net.bus import Keys
from cams.net.messages import decode
from cams.net.record import read_recording

pytestmark = pytest.mark.slow

BATCH = '''
"""Work ``work`` seconds standing; nothing counts until the whole batch is done."""
from cams.behavior import Behavior, Status, StepResult


class Batch(Behavior):
    name = "batch"

    def start(self, task, progress):
        super().start(task, 0.0)  # a takeover starts the batch again
        self.left = task.work

    def step(self, dt):
        self.robot.drive(0.0, 0.0)
        self.left -= dt
        if self.left <= 1e-9:
            return StepResult(Status.SUCCESS, 1.0)
        return StepResult(Status.RUNNING, 0.0)
'''


@pytest.fixture(scope="module")
def batch_env(tmp_path_factory):
    """PYTHONPATH for child processes holding an installed-looking ``batch`` plug-in."""
    root = tmp_path_factory.mktemp("batch-plugin")
    (root / "cams_test_batch.py").write_text(textwrap.dedent(BATCH))
    info = root / "cams_test_batch-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: cams-test-batch\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text("[cams.behaviors]\nbatch = cams_test_batch:Batch\n")
    return {"PYTHONPATH": os.pathsep.join([str(root), os.environ.get("PYTHONPATH", "")])}


def mission(
    directory, *, robots, tasks, adaptive=True, time_limit=60.0, behavior="batch", spacing=1.0
):
    lines = [
        textwrap.dedent(f"""
        [mission]
        id = "adaptive"
        seed = 5
        time_limit = {time_limit}
        tick = 0.5

        [terrain]
        generator = "flat"
        size = [24, 24]
        resolution = 0.5

        [alliance]
        theta = 1.0
        delta_fast = 5.0
        delta_slow = 0.001
        tau = 2.0
        rho = 2.0
        phi = 4.0
        psi = 2.0
        lambda = 200.0
        adaptive = {str(adaptive).lower()}
        """)
    ]
    for i in range(robots):
        lines.append(
            f'[[robots]]\nid = "r{i}"\nmodel = "atrv-mini"\n'
            f'start = [{1.0 + spacing * i}, 1.0, 1.57]\nbehaviors = ["{behavior}"]\n'
        )
    lines += tasks
    path = directory / "adaptive.toml"
    path.write_text("\n".join(lines))
    return path


def events(out, kind=None):
    """Every recorded robot event (decoded), optionally of one kind."""
    keys, found = Keys("adaptive"), []
    for rec in read_recording(out):
        if rec.payload is not None and keys.kind_of(rec.key)[0] == "event":
            ev = decode("event", rec.payload)
            if kind is None or ev.event == kind:
                found.append(ev)
    return found


BATCH_TASK = '[[tasks]]\nid = "batch"\nbehavior = "batch"\nwork = 12.0\n'


@pytest.mark.parametrize("adaptive", [True, False])
def test_long_task_nine_robots(tmp_path, launch, batch_env, adaptive):
    """12 s of work, phi = 4 s: handed over at most once with L-ALLIANCE, forever without."""
    path = mission(tmp_path, robots=9, tasks=[BATCH_TASK], adaptive=adaptive, time_limit=40.0)
    out = tmp_path / "run"
    code = launch(path, out, "--speed", "max", "--quiet", env=batch_env).wait(600)
    (task,) = summary(out)["tasks"]
    if adaptive:
        assert code == 0, summary(out)
        assert task["done"] and task["handovers"] <= 1
        assert task["finished"] <= 12.0 + 2 * 4.0  # no restart lost a batch
        phis = [ev.detail["phi"] for ev in events(out, "estimate") if "phi" in ev.detail]
        assert phis and min(phis) >= 1.5 * 12.0  # tolerance x estimate, not the constant 4 s
    else:
        assert code == 1 and summary(out)["result"] == "timeout"
        assert not task["done"] and task["handovers"] >= 4  # a new holder every phi + psi
        assert len(task["holders"]) >= 2  # passed back and forth: ties go to the lowest id


DRIVE = '[[tasks]]\nid = "drive"\nbehavior = "path_planner"\ngoal = [9.0, 9.0, 0.0]\n'


def drive_run(tmp_path, launch, *args, name="run"):
    """3 robots, one 11 m drive; r0 wins the tie for it (lowest id) and is the holder.

    The robots stand 3.5 m apart, so a teammate that takes over does not have to
    go round the faulty holder (robots are solid), which would cost it time.
    """
    path = mission(
        tmp_path, robots=3, tasks=[DRIVE], behavior="path_planner", time_limit=150.0, spacing=3.5
    )
    out = tmp_path / name
    code = launch(path, out, "--speed", "max", "--quiet", *args).wait(600)
    return code, out


def first_claim(out, robot):
    """(time, estimate, phi) of the first estimate a teammate made of ``robot``'s claim."""
    return min(
        (ev.t, ev.detail["estimate"], ev.detail["phi"])
        for ev in events(out, "estimate")
        if ev.detail.get("robot") == robot and "phi" in ev.detail
    )


@pytest.mark.parametrize("fault", ["stall", "slow:0.3"])
def test_stuck_or_slow_holder_taken_over_within_tolerance(tmp_path, launch, fault):
    """Liveliness never sees these: impatience at tolerance x estimate does."""
    code, out = drive_run(tmp_path, launch, "--fault", f"r0@3:{fault}")
    s = summary(out)
    (task,) = s["tasks"]
    assert code == 0 and task["done"], s
    assert task["holders"][0] == "r0" and task["done_by"] != "r0"
    assert task["handovers"] == 1
    assert all(r["alive"] for r in s["robots"])  # the node kept broadcasting
    _, estimate, phi = first_claim(out, "r0")
    assert phi == pytest.approx(1.5 * estimate)
    claimed = min(ev.t for ev in events(out, "activate") if ev.robot == "r0")
    takeover = min(ev.t for ev in events(out, "takeover") if ev.task == "drive")
    period = 1.0 / 2.0 + 0.5  # one broadcast period and one tick
    assert takeover <= claimed + phi + 1.0 / 5.0 + period  # + theta / delta_fast
    assert takeover >= claimed + phi  # and not before its phi ran out
    assert any(ev.robot == "r0" and ev.event == "yield" for ev in events(out))


def test_slower_but_within_tolerance_is_left_alone(tmp_path, launch):
    """slow:0.8: wheels at 80 %, the drive ends within 1.5 x its estimate; nobody takes over.

    (The tracking controller makes up most of the loss at 0.8; below about 0.75
    the slowed robot no longer settles on the goal pose, a PP arrival matter.)
    """
    code, out = drive_run(tmp_path, launch, "--fault", "r0@3:slow:0.8")
    (task,) = summary(out)["tasks"]
    assert code == 0 and task["done_by"] == "r0" and task["handovers"] == 0
    assert task["holders"] == ["r0"]
    _, estimate, phi = first_claim(out, "r0")
    claimed = min(ev.t for ev in events(out, "activate") if ev.robot == "r0")
    assert estimate < task["finished"] - claimed < phi  # slower than planned, within tolerance
    assert not events(out, "takeover")


def test_learning_file_round_trip_changes_phi(tmp_path, launch):
    """Run 1 writes the file; run 2 starts from it: phi = tolerance x estimate x factor."""
    learn = tmp_path / "site.json"
    code, first = drive_run(tmp_path, launch, "--learn", str(learn))
    assert code == 0
    stored = json.loads(learn.read_text())
    ratio = stored["ratios"]["atrv-mini/path_planner"]
    (done,) = [ev for ev in events(first, "performance") if ev.robot == "r0"]
    assert ratio == {"n": 1, "mean": pytest.approx(done.detail["ratio"]), "spread": 0.0}
    assert 0.8 < ratio["mean"] < 1.5  # tracking keeps close to the planned time
    _, estimate1, phi1 = first_claim(first, "r0")
    assert phi1 == pytest.approx(1.5 * estimate1)  # no experience yet
    code, second = drive_run(tmp_path, launch, "--learn", str(learn), name="again")
    assert code == 0
    _, estimate2, phi2 = first_claim(second, "r0")
    assert estimate2 == pytest.approx(estimate1)  # same start, same plan
    assert phi2 == pytest.approx(1.5 * estimate2 * ratio["mean"])  # mean + 2 x spread (0)
    stored = json.loads(learn.read_text())
    assert stored["ratios"]["atrv-mini/path_planner"]["n"] == 2


def test_bad_learning_file_refused_before_start(tmp_path):
    path = mission(tmp_path, robots=1, tasks=[DRIVE], behavior="path_planner")
    bad = tmp_path / "bad.json"
    bad.write_text('{"version": 1, "ratios": {"m/b": {"n": 1, "mean": -2, "spread": 0}}}')
    proc = subprocess.run(
        [sys.executable, "-m", "cams.cli", "run", str(path), "--learn", str(bad)],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 2
    assert proc.stderr.strip().count("\n") == 0
    assert f"{bad}: ratios.m/b.mean: expected a finite number >= 0, found -2" in proc.stderr
    assert not (tmp_path / "runs").exists()
