"""Routers apart from mission control, and bounded waits (issue 13, parts 1 and 4).

Every process here is real and talks over real zenoh on 127.0.0.1.
"""

import json
import os
import signal
import subprocess
import time
from dataclasses import astuple

import msgpack
import pytest
from conftest import CAMS, ROOT, command_pids, dwell_mission, our_processes, summary

from cams.cli import EXIT_INVALID, main
from cams.net import messages
from cams.net.bus import Keys, free_endpoint
from cams.net.record import LOG, read_recording


@pytest.mark.parametrize(
    ("command", "who"),
    [(["robot", "--id", "r1"], "cams robot r1"), (["control"], "cams control")],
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


def fleet(directory, extra="", **kw):
    """Two robots, two dwell jobs; r2 less impatient, so r1 takes job0 and r2 job1 (no tie)."""
    return dwell_mission(
        directory,
        **{"work": (6.0, 3.0), "speed": 5.0, **kw},
        mission_id="fleet",
        extra="adaptive = false\n" + extra,
        robot_extra={"r2": "[robots.alliance.dwell]\ndelta_fast = 1.0\n"},
    )


def outcome(out):
    """What a run must keep whatever happens to the routers: result, end, who did what."""
    s = summary(out)
    tasks = [(t["id"], t["done_by"], t["holders"], t["finished"]) for t in s["tasks"]]
    distances = [(r["id"], r["distance"], r["alive"]) for r in s["robots"]]
    return s["result"], s["sim_time"], tasks, distances


@pytest.mark.slow
def test_two_routers_one_killed_mid_mission_same_summary(tmp_path, launch, child_env):
    """SIGKILL the router mission control and r1 are on: they move to the other one.

    The lockstep misses nothing (no tick goes on without every acknowledgement and
    promised message, no robot is taken for lost), so the run ends exactly as an
    undisturbed run of the same seed on the same two routers, and as the classic
    layout where control is the router.
    """
    mission = fleet(tmp_path)
    runs = {}
    for name, args in (
        ("classic", []),
        ("undisturbed", ["--routers", "2"]),
        ("killed", ["--routers", "2", "--fault", "router.1@1.5:kill"]),
    ):
        out = tmp_path / name
        run = launch(mission, out, "--quiet", *args, env=child_env)
        assert run.wait() == 0, run.output
        assert our_processes(str(mission)) == []
        end = summary(out)["sim_time"]
        for log in (out / "logs").iterdir():
            text = log.read_text()
            assert "going on" not in text and "failed at" not in text, f"{name}: {log.name}"
            lost = [float(t.split()[0]) for t in text.split(" lost at t=")[1:]]
            assert all(t >= end for t in lost), f"{name}: {log.name} took a robot for lost"
        runs[name] = (outcome(out), run.output)
    (classic, _), (undisturbed, _), (killed, printed) = (
        runs[k] for k in ("classic", "undisturbed", "killed")
    )
    assert classic[0] == "succeeded" and all(t[1] for t in classic[2])
    assert killed == undisturbed == classic
    struck = [
        line for line in printed.splitlines() if "fault injected: SIGKILL to router.1" in line
    ]
    assert len(struck) == 1, printed
    assert float(struck[0].rsplit("t=", 1)[1].split()[0]) < killed[1]  # mid-mission
    logs = tmp_path / "killed" / "logs"
    assert {p.name for p in logs.iterdir()} >= {"router.1.log", "router.2.log"}
    assert "router.1 killed as asked" in printed


@pytest.mark.slow
def test_a_hung_router_mid_mission_everyone_on_it_moves_to_the_other(tmp_path, launch, child_env):
    """SIGSTOP (not kill) a router mid-mission, for longer than zenoh's lease.

    A stopped router keeps its connections open, so its loss shows only when the
    lease runs out: control declares a robot that cannot acknowledge failed, the
    robots see control's token go, and once the sessions have moved to the other
    router control takes them back with their last state. The run is still one
    mission: it succeeds, no tick twice, every task finished once, energies
    continuous.
    """
    mission = fleet(tmp_path)
    out = tmp_path / "hung"
    run = launch(
        mission, out, "--quiet", "--routers", "2", "--fault", "router.1@1.5:hang:60", env=child_env
    )
    assert run.wait() == 0, run.output
    assert our_processes(str(mission)) == []
    assert "fault injected: SIGSTOP to router.1" in run.output, run.output
    assert "re-admitted" in (out / "logs" / "control.log").read_text()  # it outlasted the lease
    assert_one_mission(out)


def routers_table(endpoints):
    """The ``[bus]`` table naming these routers (TOML)."""
    return "\n[bus]\nrouters = [" + ", ".join(f'"{ep}"' for ep in endpoints) + "]\n"


@pytest.mark.slow
def test_mission_file_routers_serve_control_and_robots(tmp_path, processes):
    """`[bus] routers` alone: control and robots take their endpoints from the file, join
    both routers as clients, and the routers end cleanly on SIGTERM; a robot that finds
    the routers but never mission control gives up after its --join-timeout."""
    eps = [free_endpoint(), free_endpoint()]
    mission = fleet(tmp_path, extra=routers_table(eps))
    out = tmp_path / "run"
    for i, ep in enumerate(eps):
        processes.start(f"router{i}", "router", "--listen", ep, "--connect", eps[1 - i])
    alone = processes.start(
        "alone", "robot", "--mission", str(mission), "--id", "r1", "--join-timeout", "3"
    )
    assert alone.wait(300) == 1, processes.log("alone")
    assert "no mission control within 3 s" in processes.log("alone")
    control = processes.start("control", "control", "--mission", str(mission), "--out", str(out))
    robots = [
        processes.start(r, "robot", "--mission", str(mission), "--id", r) for r in ("r1", "r2")
    ]
    assert control.wait(300) == 0, processes.log("control")
    for r, proc in zip(("r1", "r2"), robots, strict=True):
        assert proc.wait(120) == 0, processes.log(r)
        assert f"joining {eps[0]}, {eps[1]} as zenoh client" in processes.log(r)
    assert f"joining {eps[0]}, {eps[1]} as zenoh client" in processes.log("control")
    s = summary(out)
    assert s["result"] == "succeeded" and all(t["done"] for t in s["tasks"])
    for i in range(2):
        router = processes.procs[f"router{i}"]
        assert router.poll() is None  # it outlived the mission: routing is not control's
        router.terminate()
        assert router.wait(60) == 0, processes.log(f"router{i}")
        assert "stopping" in processes.log(f"router{i}")


@pytest.mark.parametrize(
    ("routers", "problem"),
    [
        ('["tcp/127.0.0.1:7447", "tcp/127.0.0.1:7447"]', "bus.routers[1]: expected each router"),
        ('["tcp/10.0.0.2"]', "bus.routers[0]: expected an endpoint proto/host:port, found"),
        ('["10.0.0.2:7447"]', "bus.routers[0]: expected an endpoint proto/host:port, found"),
        ('["tcp/10.0.0.2:99999"]', "bus.routers[0]: expected a port in 1..65535, found 99999"),
        ('"tcp/10.0.0.2:7447"', "bus.routers: expected an array of strings, found a string"),
    ],
)
def test_bad_routers_in_the_mission_file_exit_2_saying_where(
    tmp_path, capsys, plugin_path, routers, problem
):
    mission = fleet(tmp_path, extra=f"\n[bus]\nrouters = {routers}\n")
    assert main(["validate", str(mission)]) == EXIT_INVALID
    err = capsys.readouterr().err
    assert f"{mission}: {problem}" in err, err
    assert "1 problem(s)" in err, err  # the rest of the file is fine


def test_routers_with_control_or_security_in_the_file_exit_2(tmp_path, capsys, plugin_path):
    mission = fleet(
        tmp_path,
        extra=routers_table(["tcp/10.0.0.2:7447"]) + 'control = "tcp/10.0.0.1:7500"\n'
        'security = "sec"\n',
    )
    assert main(["validate", str(mission)]) == EXIT_INVALID
    err = capsys.readouterr().err
    assert f"{mission}: bus.control: expected no control endpoint with bus.routers" in err
    assert f"{mission}: bus.security: expected no security with bus.routers" in err


@pytest.mark.parametrize(
    ("args", "said"),
    [
        (["--routers", "0"], "argument --routers: expected a whole number >= 1, found '0'"),
        (["--routers", "2", "--secure"], "--routers 2 with --secure: the access-control list"),
        (["--routers", "2", "--fault", "router.1@1:mute:2"], "a router takes only kill or hang"),
        (["--routers", "2", "--kill", "router.3@1"], "has no robot 'router.3' or router"),
        (["--kill", "router.1@1"], "mission fleet has no robot 'router.1'"),
    ],
)
def test_run_refuses_what_routers_cannot_do_exit_2(tmp_path, capsys, plugin_path, args, said):
    """Checked before anything starts: no process, no run directory."""
    mission = fleet(tmp_path)
    out = tmp_path / "run"
    try:
        code = main(["run", str(mission), "--out", str(out), "--quiet", *args])
    except SystemExit as exc:  # argparse's own usage error
        code = exc.code
    assert code == EXIT_INVALID
    err = capsys.readouterr().err
    assert said in err and "Traceback" not in err, err
    assert not out.exists()


@pytest.mark.slow
def test_robots_outlive_a_killed_control_on_routers_apart_then_give_up(tmp_path, processes):
    """Routing is not control's: SIGKILL control mid-mission and the robots stay on the
    bus, say they keep their state and wait, and exit 1 after --control-timeout."""
    eps = [free_endpoint(), free_endpoint()]
    mission = dwell_mission(
        tmp_path, work=(60.0,), speed=2.0, time_limit=300.0, extra=routers_table(eps)
    )
    for i, ep in enumerate(eps):
        processes.start(f"router{i}", "router", "--listen", ep, "--connect", eps[1 - i])
    processes.start("control", "control", "--mission", str(mission), "--out", str(tmp_path / "run"))
    robots = {
        r: processes.start(
            r, "robot", "--mission", str(mission), "--id", r, "--control-timeout", "3"
        )
        for r in ("r1", "r2")
    }
    processes.kill_under_way("control")
    for r, proc in robots.items():
        assert proc.wait(300) == 1, processes.log(r)
        said = processes.log(r)
        assert "mission control's token went away; keeping state, waiting for it" in said
        assert f"cams robot {r}: mission control is gone (unreachable for 3 s)" in said
    assert all(processes.procs[f"router{i}"].poll() is None for i in range(2))


def control_killed_under_way(tmp_path, processes, apart):
    """Two robots and control on two routers (apart) or control as the router, control
    SIGKILLed once a robot has taken a task: (mission, run dir, routes, robots)."""
    eps = [free_endpoint(), free_endpoint()]
    mission = fleet(
        tmp_path,
        work=(8.0, 4.0),
        speed=2.0,
        time_limit=300.0,
        extra=routers_table(eps) if apart else "",
    )
    out = tmp_path / "run"
    routes, robots = processes.team(mission, out, eps, apart)
    processes.kill_under_way("control")
    return mission, out, routes, robots


@pytest.mark.slow
@pytest.mark.parametrize("apart", [True, False], ids=["routers-apart", "control-routes"])
def test_control_killed_mid_mission_then_resumed_finishes_it(tmp_path, processes, apart):
    """Part 2 of the issue: SIGKILL control mid-mission (the robots keep their state and
    wait: on the routers apart, or reconnecting to control's endpoint), then `cams control
    --resume RUN_DIR`: the mission goes on from its last tick and succeeds, every task
    done exactly once, each robot's energy continuous, one recording with one start, one
    resume and no tick twice. The finished run then refuses a new recording and a second
    resume (exit 2)."""
    mission, out, routes, robots = control_killed_under_way(tmp_path, processes, apart)
    killed_at = max(clock_ticks(out))
    again = processes.start(
        "resumed", "control", "--mission", str(mission), "--resume", str(out), *routes
    )
    assert again.wait(300) == 0, processes.log("resumed")
    for r, proc in robots.items():
        assert proc.wait(120) == 0, processes.log(r)
        if not apart:  # apart, a restart within RELINK (2 s) is hidden like a router move
            assert "mission control is back" in processes.log(r)
    assert_resumed(out, killed_at)

    def control(*args):
        return subprocess.run(
            [*CAMS, "control", "--mission", str(mission), *args, *routes],
            capture_output=True,
            text=True,
            cwd=ROOT,
            env=processes.env,
            timeout=300,
        )

    refused = control("--out", str(out))
    assert refused.returncode == 2
    assert refused.stderr.strip() == (
        f"cams control: {out}: already holds a recording (bus.msgpack); give another --out, "
        f"or resume it with cams control --resume {out}"
    )
    over = control("--resume", str(out))
    assert over.returncode == 2
    assert over.stderr.startswith(f"cams control: --resume: {out}: the mission already ended")


@pytest.mark.slow
@pytest.mark.parametrize("apart", [True, False], ids=["routers-apart", "control-routes"])
def test_control_resumed_on_a_recording_short_of_the_last_tick_finishes_it(
    tmp_path, processes, apart
):
    """Control killed after the robots acknowledged a tick, before it wrote that tick
    down: the resumed control sends the tick again, and each robot answers it with the
    acknowledgement it sent before instead of stepping it twice or ignoring it (which
    left control waiting for acknowledgements that never came). The loss is made
    sure of by cutting the recording at its last tick."""
    mission, out, routes, robots = control_killed_under_way(tmp_path, processes, apart)
    killed_at = max(clock_ticks(out))
    records = list(read_recording(out))
    last = max(i for i, r in enumerate(records) if Keys("fleet").kind_of(r.key)[0] == "clock")
    packer = msgpack.Packer(use_bin_type=True)
    (out / LOG).write_bytes(b"".join(packer.pack(astuple(r)) for r in records[:last]))
    again = processes.start(
        "resumed", "control", "--mission", str(mission), "--resume", str(out), *routes
    )
    assert again.wait(300) == 0, processes.log("resumed")
    for r, proc in robots.items():
        assert proc.wait(120) == 0, processes.log(r)
        assert f"tick {killed_at}, already stepped, from a restarted control" in processes.log(r)
    assert_resumed(out, killed_at - 1)
    said = processes.log("resumed")  # it waited for no acknowledgement, nor for lost messages
    assert "no acknowledgement" not in said and "not every team message" not in said, said


@pytest.mark.slow
@pytest.mark.parametrize("hosted", [[], ["--robots-per-process", "2"]], ids=["alone", "hosted"])
def test_cams_run_resume_carries_on_a_run_whose_control_died(tmp_path, launch, child_env, hosted):
    """`cams run --resume RUN_DIR`: control SIGKILLed mid-mission ends the first run (exit 1,
    its robots stopped by the launcher). Resuming it from the run directory alone (the
    mission file named in its meta.json) starts control on the recording and fresh robot
    processes (each its own, or both in one ``cams host``), which take up their last
    recorded states: one mission, as after `cams control --resume`, and the first run's
    logs are still there."""
    mission = fleet(tmp_path, work=(8.0, 4.0), speed=2.0, time_limit=300.0)
    out = tmp_path / "run"
    robots = "host.1" if hosted else "r1"  # the log the robots write in
    first = launch(mission, out, "--quiet", *hosted, env=child_env)
    log = out / "logs" / "control.log"
    while ": activate" not in (log.read_text() if log.exists() else ""):
        assert first.proc.poll() is None, first.output
        time.sleep(0.2)  # the log is the only window into control
    (control,) = command_pids(str(mission), "control")
    os.kill(control, signal.SIGKILL)
    assert first.wait(120) == 1
    killed_at = max(clock_ticks(out))
    kept = {name: (out / "logs" / f"{name}.log").read_text() for name in ("control", robots)}
    again = launch(
        mission, None, "--resume", str(out), "--quiet", "--speed", "max", *hosted, env=child_env
    )
    assert again.wait(300) == 0, again.output
    assert_resumed(out, killed_at)
    for name, text in kept.items():
        assert (out / "logs" / f"{name}.log").read_text().startswith(text)
    assert (
        "resumed" in (out / "logs" / f"{robots}.log").read_text()
        or "re-admitted" in (out / "logs" / "control.log").read_text()
    )


@pytest.mark.parametrize(
    ("args", "says"),
    [
        (["--resume", "{out}", "--out", "{out}"], "--resume DIR is the run directory; drop --out"),
        (["--resume", "{tmp}/nowhere"], "no readable meta.json"),
        ([], "give a mission FILE, or --resume RUN_DIR"),
        (["{other}", "--resume", "{out}"], "recorded mission 'fleet', not 'other'"),
    ],
)
def test_cams_run_resume_refuses_what_it_cannot_resume(tmp_path, capsys, plugin_path, args, says):
    out = tmp_path / "run"
    out.mkdir()
    (out / "meta.json").write_text(json.dumps({"mission": "fleet", "mission_file": "x.toml"}))
    other = dwell_mission(tmp_path, mission_id="other")
    fill = {"out": out, "tmp": tmp_path, "other": other}
    assert main(["run", *(a.format(**fill) for a in args)]) == EXIT_INVALID
    err = capsys.readouterr().err
    assert says in err and "Traceback" not in err and err.count("\n") == 1, err


def assert_resumed(out, killed_at):
    """A run resumed after control died at tick ``killed_at`` ended as one mission.

    It succeeded past the kill (:func:`assert_one_mission`), with one start and
    one resume.
    """
    kinds = assert_one_mission(out)
    assert summary(out)["sim_time"] > killed_at * 0.1
    commands = [ident for _, kind, ident in kinds if kind == "control"]
    assert commands.count("start") == 1 and commands.count("resume") == 1, commands
    assert len(clock_ticks(out)) > killed_at  # it went on past the kill


def assert_one_mission(out):
    """A disturbed run still ended as one mission; its records, with kind and id.

    It succeeded with every task done exactly once, each robot's energy
    continuous, and no tick twice in its one recording.
    """
    s = summary(out)
    assert s["result"] == "succeeded" and all(t["done"] for t in s["tasks"]), s
    keys, records = Keys("fleet"), read_recording(out)
    kinds = [(r, *keys.kind_of(r.key)) for r in records]
    ticks = clock_ticks(out)
    assert ticks == list(range(1, len(ticks) + 1)), "a tick twice, or the clock restarted"
    events = [messages.decode("event", r.payload) for r, kind, _ in kinds if kind == "event"]
    for task in s["tasks"]:
        done = [e for e in events if e.event == "finished" and e.task == task["id"]]
        assert len(done) == 1, (task["id"], done)
    for robot in s["robots"]:
        energies = [
            messages.decode("state", r.payload).energy
            for r, kind, ident in kinds
            if kind == "state" and ident == robot["id"]
        ]
        assert energies == sorted(energies) and energies[-1] == robot["energy"]
    return kinds


def clock_ticks(out):
    """The clock ticks recorded in a run directory, in order."""
    keys = Keys("fleet")
    return [
        messages.decode("clock", r.payload).tick
        for r in read_recording(out)
        if keys.kind_of(r.key)[0] == "clock"
    ]
