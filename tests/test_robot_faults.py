"""Faults of robots (issue 14), end to end: real processes on a real zenoh bus.

Every test injects the fault it is about (``cams run --fault``, a crash and a
restart by hand, a run directory that cannot be written) and checks the
result, the reason and the task ledger: every task done once, by a robot that
was in the lockstep when it finished.
"""

import os
import subprocess
from pathlib import Path

import pytest
from conftest import CAMS, ROOT, dwell_mission, plugin_env, summary

from cams.net import messages
from cams.net.bus import Keys, free_endpoint
from cams.net.record import read_meta, read_recording

pytestmark = pytest.mark.slow

MORE = '''
"""Two more test behaviours: dwell_b (dwell under another name) and roll (drives ahead)."""
from cams.behavior import Status, StepResult
from cams_test_dwell import Dwell


class DwellB(Dwell):
    name = "dwell_b"


class Roll(Dwell):
    name = "roll"

    def step(self, dt):
        super().step(dt)
        self.robot.drive(1.0, 1.0)
        return StepResult(Status.SUCCESS if self.progress >= 1.0 else Status.RUNNING,
                          self.progress)
'''


@pytest.fixture(scope="module")
def more_env(tmp_path_factory, plugin_path):
    """Child environment with the dwell plug-in and the dwell_b and roll behaviours."""
    entries = {"dwell_b": "cams_test_more:DwellB", "roll": "cams_test_more:Roll"}
    root = tmp_path_factory.mktemp("more")
    return plugin_env(root, "cams_test_more", MORE, entries, plugin_path)


def mission_with(path: Path, behaviors: dict, tasks: dict, **mission_keys) -> Path:
    """Rewrite a dwell mission: robots' behaviour lists, tasks' behaviours, [mission] keys."""
    text = path.read_text()
    for robot, names in behaviors.items():
        old = f'id = "{robot}"\nmodel = "atrv-mini"\n'
        head, _, rest = text.partition(old)
        start, _, tail = rest.partition('behaviors = ["dwell"]')
        text = head + old + start + f"behaviors = {names!r}".replace("'", '"') + tail
    for task, behavior in tasks.items():
        text = text.replace(
            f'id = "{task}"\nbehavior = "dwell"', f'id = "{task}"\nbehavior = "{behavior}"'
        )
    extra = "".join(f"{k} = {v}\n" for k, v in mission_keys.items())
    path.write_text(text.replace("tick = 0.1\n", "tick = 0.1\n" + extra, 1))
    return path


class Recording:
    """What a run's recording says about the lockstep: events, admissions, states, ticks."""

    def __init__(self, out: Path, mission_id: str):
        keys = Keys(mission_id)
        self.events, self.admits, self.states, self.clocks = [], [], {}, []
        for r in read_recording(out):
            if r.payload is None:
                continue
            kind, ident = keys.kind_of(r.key)
            if kind == "event":
                self.events.append(messages.decode(kind, r.payload))
            elif kind == "admit":
                self.admits.append(messages.decode(kind, r.payload))
            elif kind == "state":
                self.states.setdefault(ident, []).append(messages.decode(kind, r.payload))
            elif kind == "clock":
                self.clocks.append((r.received, messages.decode(kind, r.payload)))

    def named(self, event: str, robot: str | None = None) -> list:
        return [e for e in self.events if e.event == event and robot in (None, e.robot)]

    def outside(self, robot: str) -> list[tuple[float, float]]:
        """Simulated spans in which ``robot`` was not in the lockstep (from the clocks)."""
        spans, left = [], None
        for _, clock in self.clocks:
            inside = robot in clock.sent
            if not inside and left is None:
                left = clock.t
            elif inside and left is not None:
                spans.append((left, clock.t))
                left = None
        if left is not None:
            spans.append((left, float("inf")))
        return spans


def assert_ledger(s: dict, rec: Recording) -> None:
    """Every task done once, by a robot that was in the lockstep when it finished."""
    assert s["result"] == "succeeded", s
    for task in s["tasks"]:
        assert task["done"] and task["done_by"] is not None, task
        spans = rec.outside(task["done_by"])
        assert not any(a <= task["finished"] < b for a, b in spans), (task, spans)
        done_msgs = [
            e for e in rec.named("finished") if e.task == task["id"]
        ]  # the behaviour's own "finished" event: exactly once
        assert len(done_msgs) == 1, (task["id"], done_msgs)


def two_tasks(tmp_path, mission_id, work=(12.0, 12.0), speed=1000.0):
    """Two robots, two dwell tasks; psi 3 s, so a robot back on a task a teammate took
    over yields it (ALLIANCE's acquiescence) rather than both finishing it."""
    path = dwell_mission(tmp_path, work=work, time_limit=120.0, speed=speed, mission_id=mission_id)
    path.write_text(path.read_text().replace("psi = 100.0", "psi = 3.0"))
    return path


@pytest.mark.parametrize("kind", ["hang", "freeze", "mute", "partition"])
def test_a_robot_under_a_fault_is_dropped_and_taken_back(tmp_path, launch, child_env, kind):
    # at 5x real time, 10 s of fault are 2 wall s: longer than the 1 s ack timeout
    mission = two_tasks(tmp_path, kind, work=(20.0, 20.0), speed=5.0)
    out = tmp_path / "run"
    run = launch(
        mission, out, "--ack-timeout", "1", "--fault", f"r2@2:{kind}:10", env=child_env,
    )  # fmt: skip
    assert run.wait() == 0, run.output
    assert "fault injected: " in run.output and f"(r2@2:{kind}:10)" in run.output
    assert "fault ended: " in run.output
    s, rec = summary(out), Recording(out, kind)
    # it left the lockstep: declared failed (no ack) or lost (its session closed)
    failed = rec.named("robot_failed", "r2")
    if kind != "partition":
        assert failed and "no acknowledgement of tick" in failed[0].detail["reason"]
    (span, *_) = rec.outside("r2")
    assert 2.0 <= span[0] < 4.0 and span[1] < float("inf")  # it left, and came back
    admit = next(a for a in rec.admits if a.robot == "r2")
    assert admit.t == pytest.approx(span[1])
    assert_ledger(s, rec)
    robots = {r["id"]: r for r in s["robots"]}
    assert robots["r1"]["alive"] and robots["r2"]["alive"]
    # it stepped on from where it was: its energy never went back
    energy = [st.energy for st in rec.states["r2"]]
    assert energy == sorted(energy)


def test_a_hung_robot_no_longer_slows_the_team(tmp_path, launch, child_env):
    mission = two_tasks(tmp_path, "slowdown", work=(6.0, 2.0))
    out = tmp_path / "run"
    run = launch(
        mission, out, "--speed", "max", "--ack-timeout", "2", "--fault", "r2@1:hang:40",
        env=child_env,
    )  # fmt: skip
    assert run.wait() == 0, run.output
    s, rec = summary(out), Recording(out, "slowdown")
    (failed,) = rec.named("robot_failed", "r2")
    after = [w for w, c in rec.clocks if c.t > failed.t]
    gaps = [b - a for a, b in zip(after, after[1:], strict=False)]
    assert len(after) > 30 and max(gaps) < 2.0  # no tick waited for the hung robot again
    assert all("r2" not in c.sent for _, c in rec.clocks if c.t > failed.t)
    assert s["tasks"][0]["done_by"] == "r1" and s["tasks"][1]["done_by"] == "r1"
    assert {r["id"]: r["alive"] for r in s["robots"]} == {"r1": True, "r2": False}


def test_stranded_task_fails_fast_naming_it(tmp_path, launch, more_env):
    mission = mission_with(
        dwell_mission(tmp_path, work=(2.0, 50.0), time_limit=600.0, mission_id="strand"),
        behaviors={"r2": ["dwell", "dwell_b"]},
        tasks={"job1": "dwell_b"},
        stranded_grace=5.0,
    )
    out = tmp_path / "run"
    run = launch(mission, out, "--speed", "max", "--kill", "r2@3", env=more_env)
    assert run.wait() == 1, run.output
    s, meta = summary(out), read_meta(out)
    assert s["result"] == "failed"
    reason = meta["reason"]
    assert "job1 (dwell_b)" in reason and "no live robot can run dwell_b" in reason
    lost_at = float(reason.split("r2 was lost at t=")[1].split(" s")[0])
    assert 3.0 <= lost_at < 6.0 and "within 5 s" in reason  # killed at 3 s, seen soon after
    assert s["sim_time"] == pytest.approx(lost_at + 5.0, abs=0.15)  # not the 600 s limit
    tasks = {t["id"]: t for t in s["tasks"]}
    assert tasks["job0"]["done"] and not tasks["job1"]["done"]


def test_no_robot_left_waits_rejoin_grace_then_fails(tmp_path, launch, child_env):
    mission = two_tasks(tmp_path, "empty", work=(30.0, 30.0))
    out = tmp_path / "run"
    run = launch(
        mission, out, "--speed", "max", "--rejoin-grace", "2", "--kill", "r1@1",
        "--kill", "r2@1", env=child_env,
    )  # fmt: skip
    assert run.wait() == 1, run.output
    assert read_meta(out)["reason"] == "no robot is alive (none came back within 2 s)"


def test_a_restarted_robot_resumes_from_its_last_state(tmp_path, launch, more_env):
    mission = mission_with(
        dwell_mission(tmp_path, work=(40.0, 12.0), time_limit=900.0, speed=2.0, mission_id="back"),
        behaviors={"r1": ["dwell"], "r2": ["roll"]},
        tasks={"job1": "roll"},
        stranded_grace=800.0,  # time for a restart on a busy machine
    )
    out = tmp_path / "run"
    run = launch(mission, out, "--quiet", "--kill", "r2@3", env=more_env)
    while "SIGKILL to r2" not in (line := run.proc.stdout.readline()):
        assert line, run.output
        run.output += line
    env = {**os.environ, **more_env}
    again = subprocess.Popen(
        [*CAMS, "robot", "--mission", str(mission), "--id", "r2", "--connect", run.endpoint],
        cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
    )  # fmt: skip
    try:
        code = run.wait(timeout=900)
        again_out, _ = again.communicate(timeout=120)
    finally:
        if again.poll() is None:
            again.kill()
            again.wait()
    assert code == 0, run.output + again_out
    assert again.returncode == 0, again_out
    s, rec = summary(out), Recording(out, "back")
    admit = next(a for a in rec.admits if a.robot == "r2")
    before = [st for st in rec.states["r2"] if st.tick <= admit.state.tick]
    assert admit.state == before[-1] and admit.state.distance > 0.1  # it had driven before
    (resumed,) = rec.named("resumed", "r2")
    assert resumed.detail["distance"] == admit.state.distance
    first = next(st for st in rec.states["r2"] if st.tick >= admit.tick)
    step = 2 * 0.1 * 1.0 * 0.25  # two ticks at most at the wheel speed (r <= 0.25 m)
    assert abs(first.pose[0] - admit.state.pose[0]) < step  # no teleport to the start
    assert abs(first.pose[1] - admit.state.pose[1]) < step
    assert first.distance >= admit.state.distance and first.energy >= admit.state.energy
    assert_ledger(s, rec)
    tasks = {t["id"]: t for t in s["tasks"]}
    assert tasks["job1"]["done_by"] == "r2"
    assert {r["id"]: r["alive"] for r in s["robots"]} == {"r1": True, "r2": True}


def test_an_unwritable_run_directory_is_refused_before_start(tmp_path, child_env):
    mission = two_tasks(tmp_path, "nowrite")
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    control = ["control", "--mission", str(mission), "--listen", free_endpoint()]
    for cmd in (["run", str(mission)], control):
        done = subprocess.run(
            [*CAMS, *cmd, "--out", str(blocker / "run")],
            capture_output=True, text=True, timeout=120, env={**os.environ, **child_env},
        )  # fmt: skip
        assert done.returncode == 2, done
        lines = done.stderr.strip().splitlines()
        assert len(lines) == 1 and "cannot write the run directory" in lines[0], done.stderr
        assert str(blocker / "run") in lines[0] and "Traceback" not in done.stdout
