"""L-ALLIANCE (issue 15) in the engine: adaptive phi and lambda, stall, learning, choice.

These drive :class:`cams.team.teamsim.TeamSim` (engines trading messages in
simulated time) and the engine alone; the same rules over real processes and
zenoh are in ``tests/test_adaptive_run.py``.
"""

import json
import math

import pytest

from cams.config.mission import AllianceParams
from cams.runtime.faults import Fault
from cams.team.alliance import YIELD, Alliance, TeammateActivity
from cams.team.learning import Performance
from cams.team.teamsim import SimTask, TeamSim

TICK = 0.1


def params(**kw):
    base = dict(
        theta=1.0,
        delta_slow=0.01,
        delta_fast=5.0,
        phi=10.0,
        psi=5.0,
        lambda_=400.0,
        rho=10.0,
        tau=1.0,
        adaptive=True,
        tolerance=1.5,
    )
    base.update(kw)
    return AllianceParams(**base)


def stints(run, task):
    """(robot, first, last) of every stretch of ticks a robot had ``task`` active."""
    out, open_ = [], {}
    for a in run.trace:
        on = open_.get(a.robot)
        if a.task == task:
            if on is None:
                open_[a.robot] = [a.time, a.time]
            else:
                on[1] = a.time
        elif on is not None:
            out.append((a.robot, *open_.pop(a.robot)))
    out += [(r, *on) for r, on in open_.items()]
    return sorted((s for s in out if s[2] > s[1]), key=lambda s: s[1])


def handovers(run, task):
    held = stints(run, task)
    return sum(a[0] != b[0] for a, b in zip(held, held[1:], strict=False))


def finished(run, task):
    """Time the task first reached progress 1 in any engine's broadcast, or None."""
    return next((a.time for a in run.broadcasts if task in a.done), None)


def team(n=8, adaptive=True, task_s=60.0, **kw):
    robots = [f"r{i}" for i in range(n)]
    sets = {r: {"dig": params(adaptive=adaptive, **kw)} for r in robots}
    return robots, sets, [SimTask("dig", task_s)]


def test_long_task_adaptive_holds_fixed_phi_churns():
    """A 60 s task, phi = 10 s, 8 robots: Parker hands it on every phi; L-ALLIANCE never.

    (Progress carries over in the abstract team, so churn costs no time here; the
    run with a task whose progress restarts on takeover is the end-to-end test.)
    """
    robots, sets, tasks = team(adaptive=False)
    fixed = TeamSim(sets, tasks, tick=TICK, estimates=True).run(120.0)
    robots, sets, tasks = team(adaptive=True)
    adaptive = TeamSim(sets, tasks, tick=TICK, estimates=True).run(120.0)
    assert handovers(fixed, "dig") >= 3  # taken over each time phi ran out
    assert handovers(adaptive, "dig") == 0
    assert finished(adaptive, "dig") == pytest.approx(60.0, abs=1.0)


def test_without_estimator_adaptive_is_parker():
    """No estimates: adaptive sets behave exactly as Parker's (same trace)."""
    robots, sets, tasks = team(adaptive=True)
    a = TeamSim(sets, tasks, tick=TICK).run(40.0)
    robots, sets, tasks = team(adaptive=False)
    b = TeamSim(sets, tasks, tick=TICK, estimates=True).run(40.0)
    assert [(m.robot, m.time, m.task) for m in a.trace] == [
        (m.robot, m.time, m.task) for m in b.trace
    ]


def test_stalled_holder_taken_over_within_tolerance_and_yields():
    """r0 claims first and makes no progress: taken over by 1.5 x 60 s (+ one period)."""
    robots, sets, tasks = team(n=3, lambda_=1000.0)
    run = TeamSim(sets, tasks, tick=TICK, estimates=True, stalled={("r0", "dig")}).run(200.0)
    held = stints(run, "dig")
    assert held[0][0] == "r0"
    taker = next(s for s in held if s[0] != "r0")
    assert 60.0 <= taker[1] <= 1.5 * 60.0 + 1.0 / params().rho + params().theta / 5.0 + TICK
    assert any(e.kind == YIELD and e.task == "dig" for e in run.events["r0"])
    assert finished(run, "dig") is not None


def test_stall_time_takes_over_before_a_long_constant_phi():
    """phi = 1000 s, but progress has not moved for stall_time: taken over long before."""
    slow = dict(phi=1000.0, lambda_=2000.0, delta_slow=0.001)  # theta / delta_slow > 150 s
    robots, sets, tasks = team(n=3, stall_time=20.0, **slow)
    run = TeamSim(sets, tasks, tick=TICK, estimates=True, stalled={("r0", "dig")}).run(150.0)
    taker = next(s for s in stints(run, "dig") if s[0] != "r0")
    assert 20.0 <= taker[1] <= 22.0
    # the default stall_time is tolerance x estimate (60 s): taken over at 90 s
    robots, sets, tasks = team(n=3, **slow)
    run = TeamSim(sets, tasks, tick=TICK, estimates=True, stalled={("r0", "dig")}).run(150.0)
    taker = next(s for s in stints(run, "dig") if s[0] != "r0")
    assert 90.0 <= taker[1] <= 92.0
    # a holder that makes progress keeps the constant phi: nobody takes over
    calm = TeamSim(sets, tasks, tick=TICK, estimates=True, pace={"r0": 0.5}).run(150.0)
    assert handovers(calm, "dig") == 0


@pytest.mark.parametrize(
    ("pace", "taken_over"),
    [(0.3, True), (0.8, False)],  # 1 / 0.3 = 3.3x the estimate; 1 / 0.8 = 1.25x < tolerance
)
def test_slow_holder(pace, taken_over):
    robots, sets, tasks = team(n=3)
    run = TeamSim(sets, tasks, tick=TICK, estimates=True, pace={"r0": pace}).run(300.0)
    held = stints(run, "dig")
    assert held[0][0] == "r0"
    assert (handovers(run, "dig") >= 1) is taken_over
    assert finished(run, "dig") is not None


def test_own_lambda_grows_with_own_estimate():
    """lambda = 30 s, own estimate 60 s: the holder does not give up at 30 s."""
    robots, sets, tasks = team(n=1, lambda_=30.0)
    run = TeamSim(sets, tasks, tick=TICK, estimates=True).run(80.0)
    assert finished(run, "dig") == pytest.approx(60.0, abs=1.0)
    assert not any(e.kind == "give_up" for e in run.events["r0"])
    robots, sets, tasks = team(n=1, lambda_=30.0, adaptive=False)
    fixed = TeamSim(sets, tasks, tick=TICK, estimates=True).run(80.0)
    assert any(e.kind == "give_up" for e in fixed.events["r0"])


def test_ready_sets_choose_shortest_own_estimate():
    """Two sets ready at the same tick: the one this robot is fastest at wins, not list order."""
    sets = {"r0": {"far": params(), "near": params()}}
    tasks = [SimTask("far", 50.0), SimTask("near", 5.0)]
    run = TeamSim(sets, tasks, tick=TICK, estimates=True).run(1.0)
    assert run.first_active("r0", "near") is not None and run.first_active("r0", "far") is None
    fixed = {"r0": {"far": params(adaptive=False), "near": params(adaptive=False)}}
    run = TeamSim(fixed, tasks, tick=TICK, estimates=True).run(1.0)
    assert run.first_active("r0", "far") is not None  # Parker: first set wins the tie


@pytest.mark.parametrize("adaptive", [True, False])
def test_each_robot_takes_what_it_is_best_at(adaptive):
    """ra is fast at B, rb at A; both ready for both at once, A listed first."""
    sets = {
        r: {"A": params(adaptive=adaptive), "B": params(adaptive=adaptive)} for r in ("ra", "rb")
    }
    durations = {("ra", "A"): 50.0, ("ra", "B"): 10.0, ("rb", "A"): 10.0, ("rb", "B"): 50.0}
    tasks = [SimTask("A", 30.0), SimTask("B", 30.0)]
    run = TeamSim(sets, tasks, tick=TICK, estimates=True, durations=durations).run(60.0)
    done = max(finished(run, "A"), finished(run, "B"))
    if adaptive:
        assert run.first_active("rb", "A") is not None and run.first_active("ra", "B") is not None
        assert done == pytest.approx(10.0, abs=1.0)
    else:  # Parker: list order, the lower id wins the tie for A and is slow at it
        assert run.first_active("ra", "A") is not None
        assert done == pytest.approx(50.0, abs=1.0)


class Fixed:
    """An estimator that always says ``seconds``."""

    def __init__(self, seconds):
        self.seconds = seconds

    def estimate(self, robot, task, since):
        return self.seconds

    def kind(self, robot, task):
        return "m/b"


def test_patience_is_tolerance_times_estimate_times_learned_factor(tmp_path):
    e = Alliance("me", {"t": params()}, Fixed(40.0))
    e.hear(TeammateActivity("k", 0.0, "t", 0.0))
    assert e.patience("k", "t", 1.0) == pytest.approx(60.0)
    perf = Performance()
    for actual in (48.0, 52.0, 50.0):  # ratios 1.2, 1.3, 1.25: mean 1.25, spread 0.05
        perf.add("m/b", actual, 40.0)
    path = tmp_path / "learn.json"
    perf.save(path)
    learned = Performance.load(path)
    assert learned.to_json() == json.loads(path.read_text()) == perf.to_json()
    assert learned.factor("m/b") == pytest.approx(1.25 + 2 * 0.05)
    e2 = Alliance("me", {"t": params()}, Fixed(40.0), learned)
    e2.hear(TeammateActivity("k", 0.0, "t", 0.0))
    assert e2.patience("k", "t", 1.0) == pytest.approx(1.5 * 40.0 * 1.35)
    # a completed claim adds a sample: k took 80 s against 40 s estimated
    assert e2.completed("t", "k", 80.0) == pytest.approx(2.0)
    assert learned.ratios["m/b"].n == 4


@pytest.mark.parametrize(
    ("content", "where"),
    [
        ("{", "expected a JSON learning file"),
        ('{"version": 7, "ratios": {}}', "version: expected 1, found 7"),
        ('{"version": 1, "ratios": []}', "ratios: expected a table"),
        ('{"version": 1, "ratios": {"a/b": {"n": -1, "mean": 1, "spread": 0}}}', "a/b.n"),
        ('{"version": 1, "ratios": {"a/b": {"n": 1, "mean": "x", "spread": 0}}}', "a/b.mean"),
        ('{"version": 1, "ratios": {"a/b": {"n": 1, "mean": 1, "spread": NaN}}}', "a/b.spread"),
    ],
)
def test_bad_learning_file_names_file_and_key(tmp_path, content, where):
    path = tmp_path / "bad.json"
    path.write_text(content)
    with pytest.raises(ValueError, match=f"^{path}: ") as err:
        Performance.load(path)
    assert where in str(err.value) and "\n" not in str(err.value)


def test_missing_learning_file_is_no_experience(tmp_path):
    perf = Performance.load(tmp_path / "none.json")
    assert perf.factor("any/thing") == 1.0
    assert not math.isnan(perf.factor("x"))


# --- faults, summary and validation --------------------------------------------------------


def test_stall_and_slow_fault_kinds():
    from cams.runtime.faults import parse_fault, wheel_scale  # noqa: I001

    assert parse_fault("r1@5:stall") == Fault("r1", 5.0, "stall")
    assert parse_fault("r1@5:slow:0.3") == Fault("r1", 5.0, "slow", 0.3)
    for bad, words in (("r1@5:slow:0", "slow needs FACTOR"), ("r1@5:slow:1.5", "slow needs")):
        with pytest.raises(ValueError, match=words):
            parse_fault(bad)
    with pytest.raises(ValueError, match="stall takes no argument"):
        parse_fault("r1@5:stall:2")
    assert wheel_scale("r1@5:stall", "r1", 1.0) == 0.0
    assert wheel_scale("r1@5:slow:0.3", "r1", 1.0) == pytest.approx(0.3)
    assert wheel_scale("r1@5:slow:0.3", "r2", 1.0) == 1.0  # aimed at another robot
    assert wheel_scale("r1@5:kill", "r1", 0.7) == 0.7  # not a wheel fault
    assert wheel_scale("garbage", "r1", 0.7) == 0.7


def test_every_fault_kind_is_carried_out():
    from cams.runtime.faults import KINDS
    from cams.runtime.launch import STRIKES, TOLD

    assert set(KINDS) == set(STRIKES) | set(TOLD) and not set(STRIKES) & set(TOLD)


def state(robot, t, task):
    from cams.net.messages import State

    return State(
        robot=robot,
        tick=round(t * 10),
        t=t,
        pose=[0.0, 0.0, 0.0],
        v=0.0,
        omega=0.0,
        wheels=[0.0, 0.0],
        distance=0.0,
        energy=0.0,
        clearance=None,
        task=task,
        replans=0,
        takeovers=0,
        team_sent=0,
        sent=0,
        received=0,
        dropped=0,
        refused=0,
    )


def test_ledger_holders_skip_tie_losers_and_count_handovers(tmp_path, plugin_path):
    """a and b claim at 0.1; b lets go first (tie lost). a holds, then c takes over."""
    from conftest import dwell_mission

    from cams.config.mission import load_mission
    from cams.runtime.ledger import TaskLedger

    ledger = TaskLedger(load_mission(dwell_mission(tmp_path, robots=("a", "b", "c"))))
    timeline = {
        "a": ["job0"] * 30 + [None] * 10,
        "b": ["job0"] * 3 + [None] * 37,  # held 3 ticks but lost the same-instant tie
        "c": [None] * 20 + ["job0"] * 20,
        "d": [None] * 40,
    }
    for k in range(40):
        for robot, tasks in timeline.items():
            if robot in ("a", "b", "c"):
                ledger.held(state(robot, round(0.1 * (k + 1), 6), tasks[k]))
    (task,) = ledger.summary()
    assert task["holders"] == ["a", "c"] and task["handovers"] == 1


def test_validate_warns_when_fixed_phi_is_shorter_than_a_task(tmp_path):
    """adaptive = false, phi = 4 s, an 11 m drive: one warning line for it, exit 0."""
    import subprocess
    import sys

    text = """
[mission]
id = "warn"
[terrain]
generator = "flat"
size = [24, 24]
resolution = 0.5
[alliance]
phi = {phi}
adaptive = {adaptive}
[[robots]]
id = "r0"
model = "atrv-mini"
start = [1.0, 1.0, 0.0]
behaviors = ["path_planner"]
[[tasks]]
id = "far"
behavior = "path_planner"
goal = [9.0, 9.0, 0.0]
[[tasks]]
id = "near"
behavior = "path_planner"
goal = [1.5, 1.0, 0.0]
"""
    outputs = {}
    for name, phi, adaptive in (("fixed", 4.0, "false"), ("adaptive", 4.0, "true")):
        path = tmp_path / f"{name}.toml"
        path.write_text(text.format(phi=phi, adaptive=adaptive))
        proc = subprocess.run(
            [sys.executable, "-m", "cams.cli", "validate", str(path)],
            capture_output=True,
            text=True,
            timeout=300,
        )
        assert proc.returncode == 0, proc.stderr
        outputs[name] = [line for line in proc.stdout.splitlines() if "warning" in line]
    (line,) = outputs["fixed"]
    assert line.startswith(f"{tmp_path / 'fixed.toml'}: warning: task far: estimated ")
    assert "exceeds phi 4 s" in line and "for r0" in line
    assert outputs["adaptive"] == []
