"""ALLIANCE engine: each factor of Parker's formula alone, then teams in simulated time."""

import math
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cams.config.mission import AllianceParams, load_mission
from cams.team.alliance import GIVE_UP, RELEASED, TAKEOVER, YIELD, Alliance, TeammateActivity
from cams.team.teamsim import SimTask, TeamSim

TICK = 0.1


def params(**kw):
    base = dict(
        theta=10.0,
        delta_slow=0.1,
        delta_fast=2.0,
        phi=60.0,
        psi=30.0,
        lambda_=300.0,
        rho=2.0,
        tau=3.0,
    )
    base.update(kw)
    return AllianceParams(**base)


def run(engine, t0, t1, feedback=None, hear=()):
    """Update at every tick in [t0, t1]; ``hear`` = callable(now) -> messages."""
    fb = feedback or dict.fromkeys(engine.sets, True)
    n0, n1 = round(t0 / TICK), round(t1 / TICK)
    out = []
    for n in range(n0, n1 + 1):
        now = n * TICK
        for msg in hear(now) if callable(hear) else ():
            engine.hear(msg)
        out.append((now, engine.update(now, fb), engine.motivation))
    return out


def claim(robot, now, task="t", progress=0.0):
    return TeammateActivity(robot, now, task, progress)


# --- each factor alone -------------------------------------------------------------------


def test_threshold_and_fast_impatience_alone():
    e = Alliance("r", {"t": params()})
    trace = run(e, 0.0, 6.0)
    first = next(t for t, a, _ in trace if a == "t")
    # m = delta_fast * t reaches theta = 10 at t = 5 (to within one tick of rounding)
    assert first == pytest.approx(5.0, abs=TICK + 1e-9)
    for t, a, m in trace:
        assert m["t"] == pytest.approx(2.0 * t)
        assert (a == "t") == (m["t"] >= 10.0)


def test_slow_impatience_while_a_teammate_works_then_fast_after_phi():
    p = params(phi=20.0, theta=1000.0)
    e = Alliance("r", {"t": p})
    e.hear(claim("k", 0.0))
    e.update(0.0, {"t": True})  # consumes the first-claim reset
    trace = run(e, 0.0, 30.0, hear=lambda now: [claim("k", now)])
    m = dict((round(t, 6), mm["t"]) for t, _, mm in trace)
    # delta_slow while the claim is younger than phi
    assert m[10.0] == pytest.approx(p.delta_slow * 10.0)
    assert m[30.0] - m[25.0] == pytest.approx(2.0 * 5.0)  # delta_fast once it exceeds phi
    assert e.impatience("t", 30.0) == p.delta_fast


def test_impatience_fast_after_silence_tau_and_at_once_after_liveliness_loss():
    p = params(theta=1000.0, tau=3.0)
    e = Alliance("r", {"t": p})
    e.hear(claim("k", 0.0))
    assert e.impatience("t", 3.0) == p.delta_slow  # heard within tau
    assert e.impatience("t", 3.0 + TICK) == p.delta_fast  # silent longer than tau: failed
    e.hear(claim("k", 4.0))
    assert e.impatience("t", 4.0) == p.delta_slow
    e.lost("k", 4.0)
    assert e.impatience("t", 4.0) == p.delta_fast
    e.hear(claim("k", 3.9))  # a stale message from before the loss changes nothing
    assert e.impatience("t", 4.0) == p.delta_fast


def test_impatience_follows_a_teammate_from_task_to_task():
    """Slow on exactly the sets teammates claim now: a switch or a loss frees the old one."""
    p = params(theta=1000.0)
    e = Alliance("r", {"a": p, "b": p, "c": p})
    rates = lambda now: {j: e.impatience(j, now) for j in "abc"}  # noqa: E731
    slow, fast = p.delta_slow, p.delta_fast
    e.hear(claim("k", 1.0, "a"))
    e.hear(claim("q", 1.0, "a"))
    assert rates(1.0) == {"a": slow, "b": fast, "c": fast}
    e.hear(claim("k", 1.5, "b"))  # k moves on; q still works on a
    assert rates(1.5) == {"a": slow, "b": slow, "c": fast}
    e.hear(claim("q", 2.0, None))  # q goes idle
    assert rates(2.0) == {"a": fast, "b": slow, "c": fast}
    e.lost("k", 2.0)
    assert rates(2.0) == {"a": fast, "b": fast, "c": fast}
    e.hear(claim("q", 2.5, "c"))
    assert rates(2.5) == {"a": fast, "b": fast, "c": slow}


def test_impatience_reset_only_on_a_teammates_first_claim():
    e = Alliance("r", {"t": params(theta=1000.0)})
    run(e, 0.0, 5.0)
    assert e.motivation["t"] == pytest.approx(10.0)
    e.hear(claim("k", 5.0))
    e.update(5.1, {"t": True})
    assert e.motivation["t"] == 0.0
    e.hear(TeammateActivity("k", 5.2, None))  # k leaves the task ...
    run(e, 5.2, 10.0)
    before = e.motivation["t"]
    e.hear(claim("k", 10.05))  # ... and claims it again: not a first claim, no reset
    e.update(10.1, {"t": True})
    assert e.motivation["t"] == pytest.approx(before + 0.1 * TICK)
    e.hear(claim("k2", 10.15))  # another teammate's first claim resets again
    e.update(10.2, {"t": True})
    assert e.motivation["t"] == 0.0


def test_activity_suppression_keeps_other_sets_at_zero():
    e = Alliance("r", {"a": params(delta_fast=4.0), "b": params(delta_fast=2.0)})
    trace = run(e, 0.0, 20.0)
    assert {a for _, a, _ in trace} == {None, "a"}
    for _, a, m in trace:
        if a == "a":
            assert m["b"] == 0.0
    # without the active set, b would have crossed theta at t = 5
    assert trace[-1][2]["b"] == 0.0


class Read(dict):
    """Sensory feedback that notes which sets ALLIANCE read it for."""

    def __init__(self, **feedback):
        super().__init__(feedback)
        self.read = []

    def __getitem__(self, task):
        self.read.append(task)
        return super().__getitem__(task)


def test_suppressed_sets_are_not_asked_their_feedback_until_the_active_set_lets_go():
    e = Alliance("r", {"b": params(), "a": params(), "c": params()})
    run(e, 0.0, 6.0, feedback={"a": True, "b": False, "c": False})
    assert e.active == "a"
    held = Read(a=True, b=True, c=True)
    assert e.update(6.1, held) == "a"
    assert held.read == ["a"] and e.motivation["b"] == e.motivation["c"] == 0.0
    # a lets go: b (before it in order) and c rise from 0 by one tick of delta_fast,
    # as if worked out in turn; neither reaches theta, so nothing is active
    released = Read(a=False, b=True, c=True)
    assert e.update(6.2, released) is None
    assert sorted(released.read) == ["a", "b", "c"]
    assert e.motivation == pytest.approx({"a": 0.0, "b": 2.0 * TICK, "c": 2.0 * TICK})


def test_a_finished_set_is_not_asked_its_feedback():
    e = Alliance("r", {"a": params(), "b": params()})
    idle = Read(a=False, b=True)
    for n in range(3):
        assert e.update(n * TICK, idle, finished={"a"}) is None
    assert idle.read == ["b"] * 3
    assert e.motivation == pytest.approx({"a": 0.0, "b": 2 * 2.0 * TICK})


def test_sensory_feedback_zeroes_motivation_and_releases_the_active_set():
    e = Alliance("r", {"t": params()})
    trace = run(e, 0.0, 3.0, feedback={"t": False})
    assert all(m["t"] == 0.0 and a is None for _, a, m in trace)
    run(e, 3.1, 9.0)
    assert e.active == "t"
    assert e.update(9.1, {"t": False}) is None
    assert [ev.kind for ev in e.pop_events()][-1] == RELEASED


def test_acquiescence_psi_yields_to_a_teammate_on_the_same_task():
    p = params(psi=30.0, theta=10.0)
    e = Alliance("r", {"t": p})
    e.hear(claim("k", 0.0))  # k is known on t; then it leaves
    e.hear(TeammateActivity("k", 0.1, None))
    run(e, 0.2, 6.0)
    started = e.active_since
    assert e.active == "t"
    # k comes back to the same task: we keep it until psi, then yield
    trace = run(e, 6.1, started + 40.0, hear=lambda now: [claim("k", now)])
    stop = next(t for t, a, _ in trace if a is None)
    assert stop == pytest.approx(started + p.psi, abs=TICK + 1e-9)
    assert any(ev.kind == YIELD for ev in e.pop_events())


def test_no_yield_after_psi_without_a_teammate():
    e = Alliance("r", {"t": params(psi=10.0, lambda_=1000.0)})
    trace = run(e, 0.0, 50.0)
    assert trace[-1][1] == "t"


def test_acquiescence_lambda_gives_up_even_alone():
    p = params(lambda_=40.0)
    e = Alliance("r", {"t": p})
    trace = run(e, 0.0, 60.0)
    start = next(t for t, a, _ in trace if a == "t")
    stop = next(t for t, a, _ in trace if t > start and a is None)
    assert stop == pytest.approx(start + p.lambda_, abs=TICK + 1e-9)
    assert e.gave_up == {"t"}
    assert GIVE_UP in [ev.kind for ev in e.pop_events()]


def test_broadcast_rate_rho_and_at_once_on_change():
    e = Alliance("r", {"t": params(rho=2.0, theta=1.0, delta_fast=1.0)})
    sent = []
    for n in range(0, 31):
        now = n * TICK
        e.update(now, {"t": True})
        if e.due_broadcast(now):
            sent.append(e.broadcast(now))
    times = [round(m.time, 6) for m in sent]
    # idle at 0, 0.5; active at 1.0 (change, sent at once), then every 0.5 s
    assert times == [0.0, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0]
    assert [m.task for m in sent] == [None, None, "t", "t", "t", "t", "t"]
    assert sent[-1].motivations["t"] == pytest.approx(3.0)


def test_bad_input_is_a_clear_error():
    e = Alliance("r", {"t": params()})
    with pytest.raises(ValueError, match="missing \\['t'\\]"):
        e.update(0.0, {})
    e.update(1.0, {"t": True})
    with pytest.raises(ValueError, match="time went back"):
        e.update(0.5, {"t": True})
    with pytest.raises(ValueError, match="progress of task 't'"):
        e.hear(claim("k", 1.0, progress=1.5))
    spare = Alliance("r", {})  # no set is no error: a spare robot (spare = true) stands by
    assert spare.update(0.0, {}) is None and spare.update(1.0, {}) is None


# --- teams -----------------------------------------------------------------------------


def test_two_robots_one_task_first_to_theta_wins_other_resets_and_stands_by():
    sets = {"a": {"t": params(delta_fast=2.5)}, "b": {"t": params(delta_fast=2.0)}}
    out = TeamSim(sets, [SimTask("t", 20.0)], tick=TICK).run(40.0)
    t_a = out.first_active("a", "t")
    assert t_a == pytest.approx(10.0 / 2.5, abs=TICK + 1e-9)
    assert out.first_active("b", "t") is None
    b = [m for m in out.trace if m.robot == "b"]
    before = next(m for m in b if m.time == pytest.approx(t_a))
    after = next(m for m in b if m.time == pytest.approx(t_a + TICK))
    assert before.motivations["t"] == pytest.approx(2.0 * t_a)  # b was close to theta ...
    assert after.motivations["t"] == 0.0  # ... and reset on a's first claim
    done = next(m.time for m in out.broadcasts if m.robot == "a" and "t" in m.done)
    assert done == pytest.approx(t_a + 20.0, abs=2 * TICK + 1e-9)
    assert all(m.motivations["t"] < 10.0 for m in b)


@pytest.mark.parametrize("liveliness", [False, True])
def test_silent_robot_is_taken_over_after_tau_plus_theta_over_delta_fast(liveliness):
    p = params(delta_slow=0.1, delta_fast=2.0, tau=3.0, rho=2.0, phi=1000.0)
    sets = {"a": {"t": params(delta_fast=5.0)}, "b": {"t": p}}
    t_fail = 30.0
    out = TeamSim(
        sets, [SimTask("t", 100.0)], tick=TICK, fail_at={"a": t_fail}, liveliness=liveliness
    ).run(60.0)
    t_a = out.first_active("a", "t")
    t_b = out.first_active("b", "t")
    assert t_a == pytest.approx(2.0, abs=TICK + 1e-9) and t_b is not None
    last = max(m.time for m in out.broadcasts if m.robot == "a")
    # b's motivation restarts at a's first claim and grows at delta_slow until a counts as failed
    t_reset = t_a + TICK
    failed = t_fail if liveliness else last + p.tau
    expected = failed + (p.theta - p.delta_slow * (failed - t_reset)) / p.delta_fast
    assert t_b == pytest.approx(expected, abs=2 * TICK + 1e-9)
    rough = t_fail + (0.0 if liveliness else p.tau) + p.theta / p.delta_fast
    assert abs(t_b - rough) <= 1.0 / p.rho + p.delta_slow * t_fail / p.delta_fast + TICK
    assert any(ev.kind == TAKEOVER for ev in out.events["b"])


def test_no_progress_gives_up_after_lambda_and_a_teammate_takes_over():
    # b's patience (theta / delta_slow = 100 s) outlasts a's lambda; once a gives up, b is
    # closer to theta than a, which starts again from 0 (Parker: a may retry later)
    p = params(lambda_=50.0, delta_slow=0.1, phi=1000.0)
    sets = {"a": {"t": params(lambda_=50.0, delta_fast=2.5)}, "b": {"t": p}}
    out = TeamSim(sets, [SimTask("t", 30.0)], tick=TICK, stalled={("a", "t")}).run(120.0)
    t_a = out.first_active("a", "t")
    stop = next(t for t, j in out.active("a") if t > t_a and j is None)
    assert stop == pytest.approx(t_a + 50.0, abs=TICK + 1e-9)
    assert any(ev.kind == GIVE_UP for ev in out.events["a"])
    assert out.first_active("b", "t") is not None
    assert any(m.robot == "b" and "t" in m.done for m in out.broadcasts)


def test_after_takeover_progress_resumes_rather_than_restarting():
    sets = {"a": {"t": params(delta_fast=5.0)}, "b": {"t": params(delta_slow=0.1, phi=1000.0)}}
    out = TeamSim(sets, [SimTask("t", 50.0)], tick=TICK, fail_at={"a": 22.0}, liveliness=True).run(
        100.0
    )
    last_a = max((m for m in out.broadcasts if m.robot == "a"), key=lambda m: m.time)
    assert last_a.progress == pytest.approx(0.4, abs=0.02)
    t_b = out.first_active("b", "t")
    first_b = next(m for m in out.trace if m.robot == "b" and m.task == "t")
    assert first_b.progress >= last_a.progress  # resumed, not restarted at 0
    done = next(m.time for m in out.broadcasts if m.robot == "b" and "t" in m.done)
    assert done == pytest.approx(t_b + (1 - last_a.progress) * 50.0, abs=3 * TICK)


def test_mixed_team_only_capable_robots_work_and_haul_follows_digging():
    sets = {
        "digger": {"dig": params(delta_fast=3.0)},
        "scout": {"survey": params(), "dig": params()},
        "hauler": {"haul": params()},
    }
    tasks = [
        SimTask("survey", 10.0),
        SimTask("dig", 30.0, depends_on=("survey",)),
        SimTask("haul", 20.0, source="dig"),
    ]
    out = TeamSim(sets, tasks, tick=TICK).run(200.0)
    for robot, robot_sets in sets.items():
        assert {j for _, j in out.active(robot)} - {None} <= set(robot_sets)
    best: dict[str, float] = {}
    for m in sorted(out.broadcasts, key=lambda m: m.time):
        for j in m.done:
            best[j] = 1.0
        if m.task:
            best[m.task] = max(best.get(m.task, 0.0), m.progress)
        assert best.get("haul", 0.0) <= best.get("dig", 0.0) + 1e-12  # only what was dug
        if m.task == "dig":
            assert best.get("survey", 0.0) >= 1.0  # dependencies first
    assert best == {"survey": 1.0, "dig": 1.0, "haul": 1.0}
    assert out.first_active("scout", "survey") is not None
    assert out.first_active("digger", "dig") is not None
    assert out.first_active("scout", "dig") is None  # the digger claimed it first


# --- property: exactly one active set per robot, always --------------------------------

OPS = st.lists(
    st.one_of(
        st.tuples(
            st.just("tick"), st.floats(0.0, 5.0), st.lists(st.booleans(), min_size=3, max_size=3)
        ),
        st.tuples(
            st.just("hear"),
            st.sampled_from(["k1", "k2"]),
            st.sampled_from([None, "a", "b", "c"]),
            st.floats(0.0, 1.0),
        ),
        st.tuples(st.just("lost"), st.sampled_from(["k1", "k2"])),
    ),
    max_size=60,
)


@settings(max_examples=150, deadline=None)
@given(
    ops=OPS,
    thetas=st.lists(st.floats(0.5, 20.0), min_size=3, max_size=3),
    rates=st.lists(st.floats(0.0, 5.0), min_size=3, max_size=3),
    psi=st.floats(0.5, 20.0),
    lam=st.floats(0.5, 40.0),
)
def test_property_at_most_one_active_set_and_it_is_over_threshold(ops, thetas, rates, psi, lam):
    sets = {
        j: params(theta=th, delta_slow=r / 4, delta_fast=max(r, 0.1), psi=psi, lambda_=lam)
        for j, th, r in zip("abc", thetas, rates, strict=True)
    }
    e = Alliance("r", sets)
    now = 0.0
    for op in ops:
        if op[0] == "tick":
            now += op[1]
            active = e.update(now, dict(zip("abc", op[2], strict=True)))
            m = e.motivation
            assert active is None or active in sets
            if active is None:
                assert all(m[j] < sets[j].theta for j in sets)
            else:
                assert m[active] >= sets[active].theta
                assert all(m[j] == 0.0 for j in sets if j != active)
            assert all(v >= 0.0 and math.isfinite(v) for v in m.values())
        elif op[0] == "hear":
            e.hear(TeammateActivity(op[1], now, op[2], op[3] if op[2] else 0.0))
        else:
            e.lost(op[1], now)
    kinds = [ev.kind for ev in e.pop_events()]
    starts = kinds.count("activate") + kinds.count("takeover")
    assert starts - (len(kinds) - starts) == (e.active is not None)


@settings(max_examples=25, deadline=None)
@given(deltas=st.lists(st.floats(0.5, 5.0), min_size=3, max_size=3), fail=st.floats(1.0, 30.0))
def test_property_team_every_robot_one_set_at_a_time(deltas, fail):
    sets = {
        f"r{i}": {"x": params(delta_fast=d), "y": params(delta_fast=d / 2)}
        for i, d in enumerate(deltas)
    }
    out = TeamSim(sets, [SimTask("x", 8.0), SimTask("y", 8.0)], tick=0.5, fail_at={"r0": fail}).run(
        300.0
    )
    for m in out.trace:
        over = [j for j, v in m.motivations.items() if v > 0.0 and j != m.task]
        assert m.task is None or not over
    assert set(out.broadcasts[-1].done) == {"x", "y"}  # the survivors finish both tasks


def test_identical_robots_claiming_at_the_same_instant_settle_on_the_lower_id():
    sets = {r: {"t": params(psi=5.0)} for r in ("r2", "r1", "r3")}
    out = TeamSim(sets, [SimTask("t", 30.0)], tick=TICK).run(60.0)
    assert out.first_active("r1", "t") == out.first_active("r2", "t") == pytest.approx(5.0)
    holders = {}
    for m in out.trace:
        if m.task == "t":
            holders.setdefault(round(m.time, 6), set()).add(m.robot)
    # one tick of triple claim, then r1 alone keeps it past psi (no yield to a tie it beats)
    assert holders[5.0] == {"r1", "r2", "r3"}
    assert all(h == {"r1"} for t, h in holders.items() if t > 5.0)
    assert [ev.kind for ev in out.events["r2"]] == ["activate", "reset"]
    done = next(m.time for m in out.broadcasts if "t" in m.done)
    assert done == pytest.approx(5.0 + 30.0, abs=2 * TICK + 1e-9)


def test_psi_yield_to_an_exactly_simultaneous_claim_only_from_a_lower_id():
    for me, expect in (("r1", "t"), ("r3", None)):
        e = Alliance(me, {"t": params(psi=5.0, theta=1.0, delta_fast=10.0)})
        e.hear(claim("r2", 0.0))  # known on t before, so the later claim is no first claim
        e.hear(TeammateActivity("r2", 0.05, None))
        e.update(0.0, {"t": True})
        e.update(0.1, {"t": True})
        since = e.active_since
        assert e.active == "t"
        e.hear(claim("r2", since))  # r2 claimed at the same instant as we did
        trace = run(e, 0.2, since + 8.0, hear=lambda now: [claim("r2", now)])
        assert trace[-1][1] == expect


@pytest.mark.parametrize("name, until", [("quickstart", 600.0), ("mars-site-prep", 1500.0)])
def test_shipped_missions_engines_alone_finish_every_task_with_capable_robots(name, until):
    mission = load_mission(Path(__file__).resolve().parents[1] / "missions" / f"{name}.toml")
    sim = TeamSim.from_mission(mission)
    out = sim.run(until)
    assert set(out.broadcasts[-1].done) == {t.id for t in mission.tasks}
    behavior = {t.id: t.behavior for t in mission.tasks}
    for robot in mission.robots:
        worked = {j for _, j in out.active(robot.id)} - {None}
        assert {behavior[j] for j in worked} <= set(robot.behaviors)
        sets = Alliance.from_mission(mission, robot.id).sets
        assert set(sets) == {t.id for t in mission.tasks if t.behavior in robot.behaviors}
        assert all(
            sets[t.id] == mission.alliance[robot.id][t.behavior]
            for t in mission.tasks
            if t.id in sets
        )
