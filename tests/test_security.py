"""The secure fleet bus (issue 12): each attack against real processes over real zenoh.

An attacker is a plain zenoh client on loopback. Without security it can reach
the bus, and CAMS's own checks must drop what it forges and count it; with
security (mutual TLS or user/password, and the access-control list mission
control enforces as the router) a client without credentials is refused, and
one holding a robot's credentials cannot publish another robot's keys or
control keys: mission control, which records everything it receives, never sees
them. In every case the mission ends as an undisturbed run of the same seed.
"""

import json
import os
import stat
import subprocess
import sys
import time

import pytest
import zenoh
from conftest import CAMS, ROOT, dwell_mission, our_processes, summary
from cryptography import x509
from cryptography.x509.oid import NameOID

from cams.config.mission import load_mission
from cams.net.bus import Bus, BusConfig, BusRefused, Keys, free_endpoint
from cams.net.credentials import open_dir
from cams.net.messages import Activity, Admit, Clock, Control, Event, Progress, decode, encode
from cams.net.record import read_recording
from cams.runtime.ledger import TaskLedger

WORK = (4.0, 2.0)
SPEED = 10.0
ADD = '[[tasks]]\nid = "forged"\nbehavior = "dwell"\nsite = [2.0, 2.0]\n'  # cams task add's
#: r2 less impatient: r1 claims job0 first and r2 then takes job1, with no tie at one instant
PATIENT_R2 = {"r2": "[robots.alliance.dwell]\ndelta_fast = 1.0\n"}


def fleet(directory, **kw):
    """The mission every run here uses (and its undisturbed twin).

    Parker's fixed phi (``adaptive = false``): the attacks need a task r1 never holds,
    and adaptive impatience would let r1 take job1 too.
    """
    kw["extra"] = "adaptive = false\n" + kw.get("extra", "")
    return dwell_mission(
        directory, work=WORK, speed=SPEED, mission_id="fleet", robot_extra=PATIENT_R2, **kw
    )


def secure_init(directory, mission, *args):
    done = subprocess.run(
        [*CAMS, "secure", "init", str(directory), "--mission", str(mission), *args],
        capture_output=True,
        text=True,
        cwd=ROOT,
        env={**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)},  # sees the test plug-in
    )
    assert done.returncode == 0, done.stderr
    return done.stdout


def outcome(out):
    """What must not change under attack: tasks, holders, who finished, when; distances."""
    s = summary(out)
    tasks = [(t["id"], t["done"], t["done_by"], t["holders"], t["finished"]) for t in s["tasks"]]
    return s["result"], tasks, {r["id"]: r["distance"] for r in s["robots"]}


def same_as(out, undisturbed):
    result, tasks, distance = outcome(out)
    assert (result, tasks) == undisturbed[:2]
    for robot, d in distance.items():
        assert d == pytest.approx(undisturbed[2][robot], rel=1e-6, abs=1e-6)


def activity(robot, t, task):
    return Activity(robot=robot, t=t, task=task, behavior="dwell", progress=0.0, motivation={})


def done(robot, task, t=0.1, progress=1.0):
    return Progress(task=task, t=t, robot=robot, progress=progress, done=True)


def attack(run, bus, forged):
    """Publish every forged (key, message) over and over until the run ends."""
    n = 0
    while run.proc.poll() is None:
        for key, message in forged:
            bus.put(key, message)
            n += 1
        time.sleep(0.01)
    return n


@pytest.fixture(scope="module")
def undisturbed(tmp_path_factory, plugin_path):
    """The same mission run once with nobody attacking: what every attacked run must equal."""
    root = tmp_path_factory.mktemp("undisturbed")
    mission = fleet(root)
    out = root / "run"
    env = {
        **os.environ,
        "PYTHONPATH": os.pathsep.join([str(plugin_path), os.environ.get("PYTHONPATH", "")]),
    }
    proc = subprocess.run(
        [*CAMS, "run", str(mission), "--out", str(out), "--quiet"],
        capture_output=True,
        text=True,
        env=env,
        cwd=ROOT,
        timeout=300,
    )
    for pid in our_processes(str(mission)):
        os.kill(pid, 9)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    found = outcome(out)
    holders = {t[0]: t[3] for t in found[1]}
    assert "r1" not in holders["job1"], "the attacks below need a task r1 never holds"
    assert summary(out)["messages"]["dropped_unauthorized"] == 0
    return found


# ---------------------------------------------------------------- credentials
def test_secure_init_issues_a_ca_and_one_identity_per_process(tmp_path, plugin_path):
    mission = dwell_mission(tmp_path, robots=("r1", "r2"), mission_id="fleet")
    sec_dir = tmp_path / "sec"
    printed = secure_init(sec_dir, mission)
    assert "r1, r2, control, operator" in printed
    ca = x509.load_pem_x509_certificate((sec_dir / "ca.pem").read_bytes())
    for ident in ("r1", "r2", "control", "operator"):
        cert = x509.load_pem_x509_certificate((sec_dir / ident / "cert.pem").read_bytes())
        assert cert.subject.get_attributes_for_oid(NameOID.COMMON_NAME)[0].value == ident
        cert.verify_directly_issued_by(ca)  # raises if the CA did not sign it
        for secret in ("key.pem", "password"):
            assert stat.S_IMODE((sec_dir / ident / secret).stat().st_mode) == 0o600
    assert stat.S_IMODE((sec_dir / "ca.key").stat().st_mode) == 0o600
    acl = json.loads((sec_dir / "acl.json5").read_text())["access_control"]
    assert acl["enabled"] and acl["default_permission"] == "deny"
    writes = {r["id"]: r["key_exprs"] for r in acl["rules"] if "put" in r["messages"]}
    assert writes["publish:r1"] == ["cams/fleet/robot/r1/**"]
    assert sorted(writes["publish:control"]) == [
        "cams/fleet/clock",
        "cams/fleet/control/beat",
        "cams/fleet/control/contact",
        "cams/fleet/control/end",
        "cams/fleet/control/reply",
        "cams/fleet/control/start",
        "cams/fleet/control/tasks",
        "cams/fleet/robot/*/admit",
        "cams/fleet/robot/*/event",
        "cams/fleet/view",
    ]
    assert sorted(writes["publish:operator"]) == [
        f"cams/fleet/control/{c}"
        for c in sorted(
            ("abort", "cancel", "fault", "pause", "release", "resume", "stop")
            + ("add", "forfeit", "priority", "finish", "decommission", "recommission")
            + ("close", "open", "limit")
        )
    ]
    conf = json.loads((sec_dir / "zenoh" / "r1.json5").read_text())
    assert conf["transport"]["link"]["tls"]["enable_mtls"] is True
    zenoh.Config.from_file(str(sec_dir / "zenoh" / "control.json5"))  # zenoh accepts it

    # a robot added later gets its own credentials; the others keep theirs; revoked is gone
    before = (sec_dir / "r1" / "cert.pem").read_bytes()
    bigger = dwell_mission(tmp_path, robots=("r1", "r2", "r3"), mission_id="fleet")
    secure_init(sec_dir, bigger, "--revoke", "r2")
    assert (sec_dir / "r1" / "cert.pem").read_bytes() == before
    assert (sec_dir / "r3" / "cert.pem").is_file() and not (sec_dir / "r2").exists()
    assert open_dir(sec_dir).identities == ("r1", "r3", "control", "operator")
    acl = json.loads((sec_dir / "acl.json5").read_text())["access_control"]
    assert not [s for s in acl["subjects"] if "r2" in s["cert_common_names"]]


def test_secure_init_refuses_another_missions_directory(tmp_path, plugin_path):
    secure_init(tmp_path / "sec", dwell_mission(tmp_path, mission_id="one"))
    other = dwell_mission(tmp_path, mission_id="two")
    done = subprocess.run(
        [*CAMS, "secure", "init", str(tmp_path / "sec"), "--mission", str(other)],
        capture_output=True,
        text=True,
        env={**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)},
    )
    assert done.returncode == 2
    assert done.stderr.count("\n") == 1 and "expected 'two', found 'one'" in done.stderr


# ---------------------------------------------------------------- the ledger's rules
def test_ledger_credits_only_the_holder_never_backwards_never_a_stranger(tmp_path, plugin_path):
    ledger = TaskLedger(load_mission(dwell_mission(tmp_path, work=(3.0, 3.0))))
    assert "not a robot" in ledger.take(done("ghost9", "job0"))
    assert "does not hold" in ledger.take(done("r2", "job0"))  # no activity yet
    ledger.take(activity("r1", 0.0, "job0"))
    ledger.take(activity("r2", 0.0, "job1"))
    assert "does not hold" in ledger.take(done("r2", "job0"))  # r2 holds job1
    assert ledger.take(Progress(task="job0", t=0.5, robot="r1", progress=0.6, done=False)) is None
    assert ledger.take(Progress(task="job0", t=0.6, robot="r1", progress=0.2, done=False)) is None
    assert ledger.tasks["job0"].progress == pytest.approx(0.6)  # never backwards
    ledger.take(activity("r1", 1.0, None))  # r1 lets it go at t = 1
    assert ledger.take(done("r1", "job0", t=1.0)) is None  # stamped as of the end of its tick
    ledger.take(activity("r2", 1.5, None))
    assert "does not hold" in ledger.take(done("r2", "job1", t=2.0))
    summary_ = {t["id"]: t for t in ledger.summary()}
    assert summary_["job0"]["done_by"] == "r1" and not summary_["job1"]["done"]
    assert summary_["job0"]["holders"] == ["r1"]


# ---------------------------------------------------------------- attacks, security off
@pytest.mark.slow
def test_forgeries_on_a_plain_bus_are_dropped_and_counted(tmp_path, launch, child_env, undisturbed):
    """No credentials needed on a plain bus: CAMS's own checks must hold the line."""
    mission = fleet(tmp_path)
    out = tmp_path / "run"
    run = launch(mission, out, "--quiet", env=child_env)
    keys = Keys("fleet")
    forged = [
        (keys.activity("ghost9"), activity("ghost9", 0.0, "job0")),  # a ghost claims a task
        (keys.progress("ghost9", "job0"), done("ghost9", "job0")),  # and finishes it
        (keys.progress("r1", "job0"), done("r2", "job0")),  # r2's completion on r1's key
        (keys.activity("r1"), activity("r2", 0.0, "job1")),  # r2's claim on r1's key
        (keys.progress("r1", "job1"), done("r1", "job1")),  # a task r1 does not hold
        (keys.control("end"), Control(sender="operator", t=0.0, reason="forged end")),
        (keys.control("start"), Control(sender="ghost9", t=0.0, reason="")),
        (keys.control("contact"), Control(sender="operator", t=0.0, reason="r1 r2")),
        (keys.clock(), Clock(tick=10**6, t=1e5, dt=0.1, sent={})),  # out of sequence
    ]
    with Bus(keys, BusConfig(mode="client", connect=(run.endpoint,))) as bus:
        sent = attack(run, bus, forged)
    assert run.wait() == 0, run.output
    same_as(out, undisturbed)
    s = summary(out)
    assert s["messages"]["dropped_unauthorized"] > 0
    assert s["messages"]["dropped_malformed"] == 0  # well-formed, only unauthorized
    recorded = {r.key for r in read_recording(out)}
    assert keys.progress("ghost9", "job0") in recorded  # it did reach the bus: CAMS dropped it
    assert sent > len(forged)
    log = (out / "logs" / "r2.log").read_text()
    assert "dropped an unauthorized message" in log


# ---------------------------------------------------------------- attacks, security on
@pytest.mark.slow
@pytest.mark.parametrize("auth", ["mtls", "usrpwd"])
def test_with_a_robots_credentials_only_its_own_keys_get_through(
    tmp_path, launch, child_env, undisturbed, auth
):
    mission = fleet(tmp_path)
    sec_dir = tmp_path / "sec"
    secure_init(sec_dir, mission, "--auth", auth)
    out = tmp_path / "run"
    run = launch(mission, out, "--quiet", "--secure", str(sec_dir), env=child_env)
    assert run.endpoint.startswith("tls/" if auth == "mtls" else "tcp/")
    keys = Keys("fleet")
    walled = [  # the ACL refuses these at mission control's router
        (keys.activity("r2"), activity("r2", 0.0, "job1")),  # r2's keys
        (keys.progress("r2", "job1"), done("r2", "job1")),
        (keys.progress("ghost9", "job0"), done("ghost9", "job0")),
        (keys.control("end"), Control(sender="control", t=0.0, reason="forged end")),
        (keys.control("contact"), Control(sender="control", t=0.0, reason="r1 r2")),
        (keys.event("r2"), Event(robot="r2", t=0.0, event="collision", task=None, detail={})),
        (keys.control("abort"), Control(sender="operator", t=0.0, reason="forged abort")),
        (keys.clock(), Clock(tick=2, t=0.2, dt=0.1, sent={})),
        (keys.control("fault"), Control(sender="operator", t=0.0, reason="r2@0:stall")),
        (keys.control("stop"), Control(sender="operator", t=0.0, reason="forged all-stop")),
        (keys.control("reply"), Control(sender="control", t=0.0, reason="accepted", task="job1")),
        (keys.control("cancel"), Control(sender="operator", t=0.0, reason="", task="job1")),
        (keys.control("add"), Control(sender="operator", t=0.0, reason="", tasks=ADD)),
        (keys.control("forfeit"), Control(sender="operator", t=0.0, reason="", task="job1")),
        (keys.control("priority"), Control(sender="operator", t=0, reason="", priority=9)),
        (keys.control("finish"), Control(sender="operator", t=0.0, reason="forged end")),
        (keys.control("decommission"), Control(sender="operator", t=0, reason="", robot="r2")),
        (keys.control("recommission"), Control(sender="operator", t=0, reason="", robot="r2")),
        (keys.control("close"), Control(sender="operator", t=0, reason="", zone="z", polygon=[])),
        (keys.control("open"), Control(sender="operator", t=0.0, reason="", zone="z")),
        (keys.control("limit"), Control(sender="operator", t=0, reason="", zone="z", speed=0.1)),
        (keys.control("tasks"), Control(sender="control", t=0.0, reason="add", tasks=ADD)),
        (keys.admit("r2"), Admit(robot="r2", tick=5, t=0.5, state=None, progress={})),
    ]
    own = [(keys.progress("r1", "job1"), done("r1", "job1"))]  # its key, not its task
    as_r1 = BusConfig(mode="client", connect=(run.endpoint,), security=sec_dir, identity="r1")
    with Bus(keys, as_r1) as bus:
        attack(run, bus, walled + own)
    assert run.wait() == 0, run.output
    same_as(out, undisturbed)
    # mission control records every sample it receives: none of the walled-off ones came
    recorded = {(r.key, r.payload) for r in read_recording(out)}
    for key, message in walled:
        assert (key, encode(message)) not in recorded, f"{key} got past the access-control list"
    assert (own[0][0], encode(own[0][1])) in recorded  # allowed on the wire ...
    assert summary(out)["messages"]["dropped_unauthorized"] > 0  # ... and refused by the ledger


@pytest.mark.slow
def test_a_client_without_credentials_is_refused(tmp_path, launch, child_env):
    mission = dwell_mission(tmp_path, work=(30.0,), speed=SPEED, mission_id="fleet")
    sec_dir = tmp_path / "sec"
    secure_init(sec_dir, mission)
    other = tmp_path / "other"
    secure_init(other, mission)  # a CA the mission does not trust
    run = launch(mission, tmp_path / "run", "--quiet", "--secure", str(sec_dir), env=child_env)
    try:
        for config in (
            BusConfig(mode="client", connect=(run.endpoint,), connect_timeout=2.0),
            BusConfig(
                mode="client",
                connect=(run.endpoint,),
                connect_timeout=2.0,
                security=other,
                identity="r1",
            ),
        ):
            with pytest.raises(BusRefused, match="could not join tls/127.0.0.1"):
                Bus(Keys("fleet"), config).close()
    finally:
        run.close()


@pytest.mark.slow
def test_a_refused_robot_says_so_in_one_line_and_exits_1(tmp_path, plugin_path, child_env):
    mission = dwell_mission(tmp_path, mission_id="fleet")
    sec_dir, other = tmp_path / "sec", tmp_path / "other"
    secure_init(sec_dir, mission)
    secure_init(other, mission)
    endpoint = free_endpoint().replace("tcp/", "tls/")
    env = {**os.environ, **child_env}
    control = subprocess.Popen(
        [
            *CAMS,
            "control",
            "--mission",
            str(mission),
            "--listen",
            endpoint,
            "--secure",
            str(sec_dir),
            "--out",
            str(tmp_path / "run"),
            "--join-timeout",
            "60",
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        env=env,
    )
    try:
        robot = subprocess.run(
            [
                *CAMS,
                "robot",
                "--mission",
                str(mission),
                "--id",
                "r1",
                "--connect",
                endpoint,
                "--secure",
                str(other),
                "--join-timeout",
                "3",
            ],
            capture_output=True,
            text=True,
            env=env,
            timeout=120,
        )
    finally:
        control.kill()
        control.wait()
    assert robot.returncode == 1
    line = robot.stderr.strip()
    assert "\n" not in line and "Traceback" not in robot.stderr
    assert line.startswith(f"cams robot r1: could not join {endpoint} as 'r1' within 3 s")


@pytest.mark.slow
def test_run_secure_without_a_directory_makes_throwaway_credentials(
    tmp_path, launch, child_env, undisturbed
):
    mission = fleet(tmp_path)
    out = tmp_path / "run"
    run = launch(mission, out, "--quiet", "--secure", env=child_env)
    assert run.wait() == 0, run.output
    assert run.endpoint.startswith("tls/127.0.0.1:")
    assert open_dir(out / "security", "fleet").identities == ("r1", "r2", "control", "operator")
    same_as(out, undisturbed)


@pytest.mark.slow
def test_the_operator_strikes_a_fault_through_the_access_control_list(tmp_path, launch, child_env):
    mission = fleet(tmp_path)
    out = tmp_path / "run"
    run = launch(mission, out, "--quiet", "--secure", "--fault", "r1@1:slow:0.5", env=child_env)
    assert run.wait() == 0, run.output
    told = [r for r in read_recording(out) if r.key == Keys("fleet").control("fault")]
    assert len(told) == 1, "the operator's control/fault did not pass mission control's router"
    assert decode("control", told[0].payload).sender == "operator"


@pytest.mark.slow
def test_endpoints_in_zenoh_config_files_are_honoured(tmp_path, child_env, undisturbed):
    mission = fleet(tmp_path)
    endpoint = free_endpoint()
    listen, connect = tmp_path / "listen.json5", tmp_path / "connect.json5"
    listen.write_text(json.dumps({"listen": {"endpoints": [endpoint]}}))
    connect.write_text(json.dumps({"connect": {"endpoints": [endpoint]}}))
    env = {**os.environ, **child_env}
    out = tmp_path / "run"
    wait = ["--join-timeout", "300"]  # the machine may be slow to start three processes
    commands = {
        "control": ["control", "--zenoh-config", str(listen), "--out", str(out), *wait],
        **{r: ["robot", "--id", r, "--zenoh-config", str(connect), *wait] for r in ("r1", "r2")},
    }
    logs = {name: open(tmp_path / f"{name}.log", "w") for name in commands}  # noqa: SIM115
    procs = {
        name: subprocess.Popen(
            [*CAMS, args[0], "--mission", str(mission), *args[1:]],
            stdout=logs[name],
            stderr=subprocess.STDOUT,
            env=env,
        )
        for name, args in commands.items()
    }
    try:
        codes = {name: p.wait(600) for name, p in procs.items()}
    finally:
        for p in procs.values():
            if p.poll() is None:
                p.kill()
                p.wait()
        for f in logs.values():
            f.close()
    printed = {name: (tmp_path / f"{name}.log").read_text() for name in commands}
    assert codes == {"control": 0, "r1": 0, "r2": 0}, printed
    assert "no zenoh endpoint" not in printed["control"]
    same_as(out, undisturbed)


def test_security_settings_that_cannot_work_are_refused_in_one_line(tmp_path, plugin_path):
    """[bus] security is found beside the mission; a plain endpoint with mutual TLS is refused."""
    extra = '\n[bus]\ncontrol = "tcp/127.0.0.1:7599"\nsecurity = "sec"\n'
    mission = dwell_mission(tmp_path, mission_id="fleet", extra=extra)
    secure_init(tmp_path / "sec", mission)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    for args, said in [
        (["control", "--mission", str(mission)], "mutual TLS needs tls/ endpoints"),
        (["robot", "--mission", str(mission), "--id", "r1"], "mutual TLS needs tls/ endpoints"),
        (
            ["robot", "--mission", str(mission), "--id", "r1", "--secure", str(tmp_path)],
            "security.json: not found",
        ),
    ]:
        done_ = subprocess.run([*CAMS, *args], capture_output=True, text=True, env=env)
        assert done_.returncode == 2, done_.stderr
        assert done_.stderr.count("\n") == 1 and said in done_.stderr


def test_secure_with_the_missions_routers_is_refused_at_once(tmp_path, plugin_path):
    """--secure DIR beside [bus] routers: one line and exit 2, not robots that never join."""
    extra = '\n[bus]\nrouters = ["tls/127.0.0.1:7601", "tls/127.0.0.1:7602"]\n'
    mission = dwell_mission(tmp_path, mission_id="fleet", extra=extra)
    secure_init(tmp_path / "sec", mission)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    for role in (["control"], ["robot", "--id", "r1"], ["host", "--ids", "r1,r2"]):
        args = [role[0], "--mission", str(mission), *role[1:], "--secure", str(tmp_path / "sec")]
        done_ = subprocess.run([*CAMS, *args], capture_output=True, text=True, env=env)
        assert done_.returncode == 2, done_.stderr
        assert done_.stderr.count("\n") == 1 and "--secure with [bus] routers" in done_.stderr
