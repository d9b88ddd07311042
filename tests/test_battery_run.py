"""Batteries end to end: real robot processes over zenoh, at --speed max in the lockstep.

Two lean missions on flat ground with one one-slot charger and 8 kJ rovers
(about 100 m of driving a charge):

- the shipped ``missions/charging.toml``: one robot whose three surveys take more
  than two charges charges twice or more, finishes, and never goes below its
  reserve; the report draws charge.png;
- a team of three: two start low at once (one charges, the other waits beside
  the charger, neither goes flat), the full one takes the first task (none of
  the low ones takes a task that would strand it), and a battery fault drops the
  full one to 2 % mid-task: it lets the task go, goes flat on its way to the
  charger (``depleted``, counted in the summary) and a teammate takes the task
  over from its progress.
"""

import math
from pathlib import Path

import pytest
from conftest import Launch, summary
from pairwise import events

from cams.net.messages import decode
from cams.net.record import read_recording

REPO = Path(__file__).resolve().parents[1]
ROVER = (REPO / "robots" / "atrv-mini.toml").read_text().replace('"atrv-mini"', '"rover-e"')
BATTERY = "\n[battery]\ncapacity = 8.0\nreserve = 0.1\ncharge_power = 0.3\nrecharge_to = 0.9\n"
HEAD = """
[mission]
id = "{id}"
seed = 5
time_limit = 1500.0
tick = 0.1

[terrain]
generator = "flat"
size = [64, 64]
resolution = 0.5

[alliance]
theta = 1.0
delta_fast = 5.0
delta_slow = 0.1
tau = 1.0
rho = 4.0
phi = 100.0
psi = 100.0
lambda = 400.0

[[chargers]]
id = "dock"
at = [{dock}]
"""
TEAM = (
    HEAD.format(id="team", dock="4.0, 4.0")
    + """
[[robots]]
id = "r1"
model = "rover-e"
start = [6.0, 2.0, 0.0]
behaviors = ["survey"]
charge = 0.25

[[robots]]
id = "r2"
model = "rover-e"
start = [6.0, 6.0, 0.0]
behaviors = ["survey"]
charge = 0.25

[[robots]]
id = "r3"
model = "rover-e"
start = [2.0, 8.0, 0.0]
behaviors = ["survey"]

[[tasks]]
id = "far"
behavior = "survey"
params = { points = [[28.0, 4.0], [28.0, 28.0]] }

[[tasks]]
id = "east"
behavior = "survey"
params = { points = [[28.0, 4.0], [28.0, 16.0]] }

[[tasks]]
id = "north"
behavior = "survey"
params = { points = [[4.0, 28.0], [16.0, 28.0]] }

[[tasks]]
id = "mid"
behavior = "survey"
params = { points = [[16.0, 16.0], [26.0, 20.0]] }
"""
)


def setup_run(tmp_path: Path, text: str) -> tuple[Path, dict]:
    models = tmp_path / "models"
    models.mkdir()
    (models / "rover-e.toml").write_text(ROVER + BATTERY)
    mission = tmp_path / "m.toml"
    mission.write_text(text)
    return mission, {"CAMS_ROBOT_PATH": str(models)}


def spans(run_dir: Path, robot: str) -> list[tuple[float, float]]:
    """(start, end) of every stretch ``robot`` charged, from its events."""
    out, start = [], None
    for e in events(run_dir):
        if e.robot != robot:
            continue
        if e.event == "charging":
            start = e.t
        elif e.event in ("charged", "recharge_failed", "depleted") and start is not None:
            out.append((start, e.t))
            start = None
    return out


@pytest.mark.slow
def test_a_robot_that_must_charge_twice_finishes_above_its_reserve(tmp_path):
    out = tmp_path / "run"
    run = Launch(REPO / "missions" / "charging.toml", out, "--speed", "max", "--quiet", "--report")
    assert run.wait() == 0, run.output
    s = summary(out)
    assert s["result"] == "succeeded", run.output
    (robot,) = s["robots"]
    assert robot["charges"] >= 2 and not robot["depleted"], robot
    assert robot["min_charge"] >= 0.1, robot  # never below its reserve
    assert robot["charging_time"] == pytest.approx(
        sum(b - a for a, b in spans(out, "rover1")), abs=0.5
    )
    states = [
        decode("state", r.payload)
        for r in read_recording(out)
        if r.payload is not None and r.key.endswith("/state")
    ]
    assert min(st.charge for st in states) == pytest.approx(robot["min_charge"])
    assert "min charge" in run.output  # the launcher's summary lines
    assert (out / "report" / "charge.png").stat().st_size > 10_000
    assert "Batteries" in (out / "report" / "report.md").read_text()


@pytest.mark.slow
def test_low_robots_queue_for_one_slot_and_a_flat_robots_task_is_taken_over(tmp_path):
    mission, env = setup_run(tmp_path, TEAM)
    out = tmp_path / "run"
    run = Launch(
        mission, out, "--speed", "max", "--quiet", "--fault", "r3@20:battery:0.02", env=env
    )
    assert run.wait() == 0, run.output
    s = summary(out)
    assert s["result"] == "succeeded", run.output
    robots = {r["id"]: r for r in s["robots"]}
    log = events(out)
    # a task that would strand a low robot is not taken by it: the full one takes the first
    first = {r: next(e for e in log if e.robot == r and e.event in ("activate", "recharge"))
             for r in robots}  # fmt: skip
    assert first["r3"].event == "activate", first
    assert first["r1"].event == first["r2"].event == "recharge", first
    # two low at once, one slot: one charges, the other waits (the slot never holds two)
    (a1, b1), (a2, _) = spans(out, "r1")[0], spans(out, "r2")[0]
    assert a1 < b1 <= a2, (spans(out, "r1"), spans(out, "r2"))
    everyone = sorted(sp for r in ("r1", "r2") for sp in spans(out, r))
    assert all(b <= a for (_, b), (a, _) in zip(everyone, everyone[1:], strict=False)), everyone
    waiting = [
        decode("state", rec.payload)
        for rec in read_recording(out)
        if rec.payload is not None and rec.key.endswith("/r2/state")
    ]
    beside = [st for st in waiting if a1 + 1.0 < st.t < b1]
    assert beside and all(math.dist(st.pose[:2], (4.0, 4.0)) > 1.5 for st in beside)
    assert not robots["r1"]["depleted"] and not robots["r2"]["depleted"], robots
    assert robots["r1"]["charges"] >= 1 and robots["r2"]["charges"] >= 1
    # the fault: r3 lets its task go, goes flat, leaves the team; its task is taken over
    assert robots["r3"]["depleted"] and not robots["r3"]["alive"], robots["r3"]
    assert robots["r3"]["min_charge"] == 0.0
    short = next(e for e in log if e.robot == "r3" and e.event == "energy_short")
    flat = next(e for e in log if e.robot == "r3" and e.event == "depleted")
    assert 20.0 <= short.t <= flat.t
    taken = [e for e in log if e.event == "takeover" and e.task == short.task and e.robot != "r3"]
    assert taken and taken[0].t > short.t, taken
    task = next(t for t in s["tasks"] if t["id"] == short.task)
    assert task["done"] and task["holders"][0] == "r3" and task["done_by"] != "r3", task
    assert s["collisions"] == 0
