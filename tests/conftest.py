"""Shared fixtures: a test behaviour installed as a real third-party plug-in, tiny missions,
and `cams run` as a supervised child process."""

import contextlib
import importlib
import importlib.util
import json
import os
import shutil
import signal
import subprocess
import sys
import textwrap
import time
from importlib import metadata
from pathlib import Path

import pytest

from cams.planning import warm_up

ROOT = Path(__file__).resolve().parent.parent
CAMS = [sys.executable, "-m", "cams.cli"]

PLUGIN = '''
"""A behaviour that works where the robot stands: progress grows by dt / work."""
from cams.behavior import Behavior, Status, StepResult


class Dwell(Behavior):
    name = "dwell"
    accepts = ("site",)

    def start(self, task, progress):
        super().start(task, progress)
        self.robot.emit("dwell_start", progress=progress)

    def step(self, dt):
        self.robot.drive(0.0, 0.0)
        self.progress = min(1.0, self.progress + dt / max(self.task.work, 1e-9))
        return StepResult(Status.SUCCESS if self.progress >= 1.0 else Status.RUNNING,
                          self.progress)
'''


def _builds_offline():
    """Whether this interpreter's own setuptools can build a wheel (>= 70.1, or with wheel)."""
    try:
        version = metadata.version("setuptools")
    except metadata.PackageNotFoundError:
        return False
    major, minor = (int(v) for v in version.split(".")[:2])
    return (major, minor) >= (70, 1) or importlib.util.find_spec("wheel") is not None


def pip(*args):
    """``pip`` of the interpreter running the tests."""
    return subprocess.run(
        [sys.executable, "-m", "pip", *args], capture_output=True, text=True, check=False
    )


@contextlib.contextmanager
def pip_installed(src: Path, dist: str, module: str, work: Path):
    """Install the package at ``src`` (copied to ``work``) here; uninstall it after."""
    copy = shutil.copytree(src, work)  # keep build litter out of the tree
    # build with the interpreter's own setuptools when it can, else pip fetches a build backend
    isolation = ["--no-build-isolation"] if _builds_offline() else []
    try:
        done = pip("install", "--quiet", "--no-deps", *isolation, str(copy))
        assert done.returncode == 0, done.stderr
        importlib.invalidate_caches()
        yield copy
    finally:
        pip("uninstall", "--yes", "--quiet", dist)
        sys.modules.pop(module, None)
        importlib.invalidate_caches()


@pytest.fixture(scope="session", autouse=True)
def numba_cache():
    """Compile the planner's kernels once, before any test starts robot processes.

    On a machine with no numba cache yet, robots started at once would each compile
    them for many seconds (``cams run`` warms them itself; tests that start
    ``cams robot`` directly rely on this).
    """
    warm_up()


@pytest.fixture(scope="module")
def beacon_plugin(tmp_path_factory):
    """Install tests/plugin (cams-beacon: parameters and a radio capability); remove it after."""
    work = tmp_path_factory.mktemp("beacon") / "pkg"
    with pip_installed(ROOT / "tests" / "plugin", "cams-beacon", "cams_beacon", work):
        yield


@pytest.fixture(scope="session")
def plugin_path(tmp_path_factory):
    """A directory holding an installed-looking distribution with the ``dwell`` behaviour.

    It is put on sys.path for this process and returned so that tests can pass it
    to child processes through PYTHONPATH: the same route a third-party package takes.
    """
    root = tmp_path_factory.mktemp("plugin")
    (root / "cams_test_dwell.py").write_text(textwrap.dedent(PLUGIN))
    info = root / "cams_test_dwell-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: cams-test-dwell\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text("[cams.behaviors]\ndwell = cams_test_dwell:Dwell\n")
    sys.path.insert(0, str(root))
    yield root
    sys.path.remove(str(root))


def plugin_env(
    root: Path,
    module: str,
    source: str,
    entries: dict,
    plugin_path: Path,
    group: str = "cams.behaviors",
) -> dict:
    """A child environment with one more installed-looking plug-in module beside ``dwell``.

    ``entries`` maps plug-in names to ``module:Class`` entry points of ``group``.
    """
    (root / f"{module}.py").write_text(textwrap.dedent(source))
    info = root / f"{module}-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {module}\nVersion: 0.1\n")
    lines = "".join(f"{name} = {target}\n" for name, target in entries.items())
    (info / "entry_points.txt").write_text(f"[{group}]\n" + lines)
    path = os.pathsep.join([str(root), str(plugin_path), os.environ.get("PYTHONPATH", "")])
    return {"PYTHONPATH": path}


@pytest.fixture
def child_env(plugin_path):
    """Environment for child processes that must see the test plug-in."""
    return {"PYTHONPATH": os.pathsep.join([str(plugin_path), os.environ.get("PYTHONPATH", "")])}


def dwell_mission(
    directory: Path,
    *,
    robots=("r1", "r2"),
    work=(3.0,),
    time_limit=60.0,
    speed=1000.0,
    mission_id="dwell",
    extra="",
    robot_extra=None,
    clock="lockstep",
) -> Path:
    """A small flat-terrain mission whose tasks are ``dwell`` tasks, one per entry of work.

    ``robot_extra`` maps a robot id to TOML lines added to its ``[[robots]]`` entry.
    """
    lines = [
        f'''
[mission]
id = "{mission_id}"
seed = 3
time_limit = {time_limit}
speed = {speed}
tick = 0.1
clock = "{clock}"

[terrain]
generator = "flat"
size = [16, 16]
resolution = 0.5

[alliance]
theta = 1.0
delta_fast = 5.0
delta_slow = 0.1
tau = 1.0
rho = 4.0
phi = 100.0
psi = 100.0
lambda = 100.0
{extra}
'''
    ]
    for i, r in enumerate(robots):
        lines.append(
            f'[[robots]]\nid = "{r}"\nmodel = "atrv-mini"\n'
            f'start = [{1.0 + i % 6}, {1.0 + i // 6}, 0.0]\nbehaviors = ["dwell"]\n'
            + (robot_extra or {}).get(r, "")
        )
    for i, w in enumerate(work):
        lines.append(
            f'[[tasks]]\nid = "job{i}"\nbehavior = "dwell"\nsite = [2.0, 2.0]\nwork = {w}\n'
        )
    path = directory / f"{mission_id}.toml"
    path.write_text("\n".join(lines))
    return path


SHORT_MISSION = """
# Two robots, three trips, a minefield and a hidden rock; r2 is killed midway.
[mission]
id = "short"
seed = 11
time_limit = 60.0
speed = 1000.0
tick = 0.1

[terrain]
generator = "mars"
size = [40, 40]
resolution = 0.5

[terrain.mars]
relief = 0.4
craters = 1
crater_radius = [1.5, 2.5]
boulders = 3
boulder_radius = [0.2, 0.3]
boulder_height = 0.2

[[prohibited]]
id = "mines"
kind = "minefield"
shape = "circle"
center = [10.0, 10.0]
radius = 2.0

[[hidden_obstacles]]
id = "rock"
kind = "boulder"
shape = "circle"
center = [3.0, 13.0]
radius = 0.8

[planner]
epsilon = 0.5
delta = 1.0

[alliance]
theta = 5.0
delta_slow = 0.2
delta_fast = 2.0
phi = 60.0
psi = 20.0
lambda = 200.0
rho = 2.0
tau = 3.0

[[robots]]
id = "r1"
model = "atrv-mini"
start = [2.0, 2.0, 0.0]
behaviors = ["path_planner"]

[[robots]]
id = "r2"
model = "atrv-mini"
start = [2.0, 4.0, 0.0]
behaviors = ["path_planner"]

[[tasks]]
id = "north"
behavior = "path_planner"
goal = [4.0, 17.0, 1.57]

[[tasks]]
id = "east"
behavior = "path_planner"
goal = [17.0, 4.0, 0.0]

[[tasks]]
id = "corner"
behavior = "path_planner"
goal = [17.0, 17.0, 0.0]
"""


@pytest.fixture(scope="session")
def recorded_run(tmp_path_factory):
    """One real short mission: ``cams run --kill r2@12 --report``, stdout a pipe.

    At 30 x real time (or slower, if that is all the machine does), so that its
    60 s last the 1 s of wall time the live view needs to show a speed-up.
    Returns (run directory, everything the launcher printed). Every process it
    started is stopped, even when the run hangs.
    """
    root = tmp_path_factory.mktemp("short-run")
    mission = root / "short.toml"
    mission.write_text(SHORT_MISSION)
    out = root / "run"
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "cams.cli",
            "run",
            str(mission),
            "--out",
            str(out),
            "--speed",
            "30",
            "--kill",
            "r2@12",
            "--report",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    try:
        printed, _ = proc.communicate(timeout=300)
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
            try:
                proc.wait(60)
            except subprocess.TimeoutExpired:
                proc.kill()
        for pid in our_processes(str(mission)):
            os.kill(pid, signal.SIGKILL)
    assert proc.returncode in (0, 1), printed  # succeeded, or timed out / failed honestly
    return out, printed


def our_processes(marker: str) -> list[int]:
    """Pids of live processes whose command line mentions ``marker`` (a unique tmp path)."""
    pids = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit() or int(entry.name) == os.getpid():
            continue
        try:
            cmdline = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode()
            status = (entry / "status").read_text()
        except OSError:
            continue
        if marker in cmdline and "State:\tZ" not in status:
            pids.append(int(entry.name))
    return pids


def command_pids(marker: str, command: str) -> list[int]:
    """Pids of our processes (see :func:`our_processes`) running ``cams COMMAND``."""
    return [
        pid
        for pid in our_processes(marker)
        if command.encode()
        in Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").split()
    ]


class Launch:
    """``cams run`` as a child process; always stopped (with everything it started)."""

    def __init__(self, mission, out, *args, env=None):
        """``cams run MISSION --out OUT ARGS``; with ``out`` None, ``cams run ARGS``."""
        self.marker = str(mission)
        where = [str(mission), "--out", str(out)] if out is not None else []
        self.proc = subprocess.Popen(
            [*CAMS, "run", *where, *args],
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            env={**os.environ, **(env or {})},
            cwd=ROOT,
            text=True,
        )
        self.output = ""  # lines before the launcher's own (e.g. the Foxglove server's address)
        first = self.proc.stdout.readline()
        while first and "recording to" not in first:
            self.output += first
            first = self.proc.stdout.readline()
        assert "recording to" in first, self.output + first
        self.endpoint = first.rsplit(" on ", 1)[1].split(";")[0]
        self.output += first

    def wait(self, timeout=240):
        try:
            rest, _ = self.proc.communicate(timeout=timeout)
        finally:
            self.close()
        self.output += rest or ""
        return self.proc.returncode

    def close(self):
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(60)
            except subprocess.TimeoutExpired:
                self.proc.kill()
        for pid in our_processes(self.marker):
            os.kill(pid, signal.SIGKILL)


@pytest.fixture
def launch():
    made = []

    def start(*args, **kw):
        made.append(Launch(*args, **kw))
        return made[-1]

    yield start
    for launched in made:
        launched.close()


def summary(out: Path) -> dict:
    """The ``summary.json`` of a run directory."""
    return json.loads((out / "summary.json").read_text())


@pytest.fixture(scope="session")
def quickstart_run(tmp_path_factory):
    """One undisturbed quickstart at ``--speed max``: (run directory, launcher output).

    Shared by the tests that compare a run against an undisturbed one of the same seed.
    """
    out = tmp_path_factory.mktemp("quickstart") / "run"
    run = Launch(ROOT / "missions" / "quickstart.toml", out, "--speed", "max")
    code = run.wait()  # always stops it, and everything it started
    assert code == 0, run.output
    return out, run.output


@contextlib.contextmanager
def spied_node(mission, robot_id: str):
    """A robot node in process on a real zenoh bus (loopback), and the list of all it puts."""
    from cams.net.bus import Bus, BusConfig, Keys, free_endpoint
    from cams.runtime.robot_node import RobotNode

    bus = Bus(Keys(mission.id), BusConfig(mode="peer", listen=(free_endpoint(),)))
    sent = []
    put = bus.put

    def spy(key, message):
        sent.append(message)
        put(key, message)

    bus.put = spy
    try:
        yield RobotNode(mission, robot_id, bus), sent
    finally:
        bus.close()


def tick_until(robot, done, limit: int, dt: float = 0.1) -> int:
    """Tick a robot node by hand (clock ticks of dt) until ``done()`` or ``limit`` ticks."""
    from cams.net.messages import Clock

    tick = 0
    while not done() and tick < limit:
        tick += 1
        robot.tick(Clock(tick=tick, t=round(tick * dt, 9), dt=dt, sent={}))
    return tick


class Processes:
    """`cams` child processes of one test, each logging to a file; all stopped at the end."""

    def __init__(self, directory, env):
        self.directory, self.env, self.procs, self.files = directory, env, {}, []

    def start(self, name, *args):
        log = open(self.directory / f"{name}.log", "w")  # noqa: SIM115 (closed in close)
        self.files.append(log)
        self.procs[name] = subprocess.Popen(
            [*CAMS, *args], stdout=log, stderr=subprocess.STDOUT, env=self.env, cwd=ROOT
        )
        return self.procs[name]

    def log(self, name):
        return (self.directory / f"{name}.log").read_text()

    def team(self, mission, out, eps, apart):
        """Control recording to ``out`` and robots r1, r2: on two routers apart at ``eps``
        (started here), or with control routing on ``eps[0]``; (control's routing args,
        the robots' processes)."""
        if apart:
            for i, ep in enumerate(eps):
                self.start(f"router{i}", "router", "--listen", ep, "--connect", eps[1 - i])
        routes = [] if apart else ["--listen", eps[0]]
        joins = [] if apart else ["--connect", eps[0]]
        self.start("control", "control", "--mission", str(mission), "--out", str(out), *routes)
        robots = {
            r: self.start(r, "robot", "--mission", str(mission), "--id", r, *joins)
            for r in ("r1", "r2")
        }
        return routes, robots

    def kill_under_way(self, name):
        """SIGKILL mission control ``name`` once a robot has taken a task (its log says so)."""
        proc, started = self.procs[name], time.monotonic()
        while ": activate" not in self.log(name):  # the log is the only window into it
            assert proc.poll() is None and time.monotonic() - started < 300, self.log(name)
            time.sleep(0.2)
        proc.kill()
        proc.wait()

    def close(self):
        for proc in self.procs.values():
            if proc.poll() is None:
                proc.kill()
                proc.wait()
        for f in self.files:
            f.close()


@pytest.fixture
def processes(tmp_path, child_env):
    made = Processes(tmp_path, {**os.environ, **child_env})
    yield made
    made.close()


@pytest.fixture
def sessions():
    """Two zenoh sessions on loopback: a peer on a free port and a client of it; both closed."""
    import zenoh

    from cams.net.bus import BusConfig, free_endpoint

    ep = free_endpoint()
    host = zenoh.open(BusConfig(mode="peer", listen=(ep,)).to_zenoh())
    try:
        peer = zenoh.open(BusConfig(mode="client", connect=(ep,)).to_zenoh())
        try:
            yield host, peer
        finally:
            peer.close()
    finally:
        host.close()
