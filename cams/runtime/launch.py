"""The launcher behind ``cams run``: mission control plus the robots' processes, supervised.

Every process is ``python -m cams.cli ...``, forked warm (:mod:`cams.runtime.forkserver`)
in its own session, so a Ctrl-C in the terminal reaches only the launcher, which
then shuts the team down in order: mission control first (it writes the summary and tells
the robots to end), then each robot, escalating from waiting to SIGTERM to
SIGKILL. Control listens on a free loopback port and the robots connect to it,
or, with ``routers`` >= 2, every process joins that many ``cams router``
processes started first (:mod:`cams.runtime.layout`). Each robot is a process of
its own, or with ``robots_per_process`` N a node of a ``cams host`` of N robots
(:mod:`cams.runtime.host`).
The launcher opens its own zenoh session, after spawning, only to inject faults
(``--fault ROBOT@SECONDS:KIND[:ARG]``, :mod:`cams.runtime.faults`, strikes when the
simulated clock reaches it) and to show progress. Each kind is carried out by
the signals in :data:`STRIKES`: one when it strikes, one when its DURATION is
over (robot-side kinds by :mod:`cams.runtime.robot_faults`). A robot of a shared
host takes no signal of its own: every fault is told to it on ``control/fault``.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import signal
import subprocess
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, Protocol

from cams.config.mission import Mission
from cams.net.bus import CONTROL_ID, OPERATOR_ID, Bus, BusConfig, BusRefused, Inbound, Keys
from cams.net.credentials import issue, open_dir
from cams.net.messages import Clock, Control, Event, State, decode
from cams.net.record import read_recording
from cams.runtime.faults import NODE_KINDS, Fault
from cams.runtime.forkserver import Forked
from cams.runtime.hosting import AUTO
from cams.runtime.hosting import choose as hosting_for
from cams.runtime.layout import Layout, check_faults, check_secure
from cams.runtime.live import LiveView
from cams.runtime.outcome import note_reason, report, run_meta, tail
from cams.runtime.robot_faults import SIGNALS
from cams.runtime.ros2_sim import ros2_sim_args
from cams.team.learning import Performance

GRACE = 10.0  # wall seconds a process gets to end by itself before SIGTERM, then SIGKILL
TAIL = 12  # lines of a child's log shown when it ended before joining

#: fault kind -> (signal when it strikes, signal when its DURATION is over, or None)
STRIKES: dict[str, tuple[int, int | None]] = {
    "kill": (signal.SIGKILL, None),
    "hang": (signal.SIGSTOP, signal.SIGCONT),
    **{kind: (sig, sig) for kind, sig in SIGNALS.items()},  # freeze, mute, partition
}


class Watcher(Protocol):
    """A view the launcher feeds from its bus (the live view; ``cams.tools``' Foxglove server)."""

    def subscribe(self, bus: Bus) -> None: ...  # noqa: D102 (see LiveView)
    def feed(self, inbound: Inbound | None) -> None: ...  # noqa: D102
    def refresh(self) -> bool: ...  # noqa: D102
    def close(self) -> None: ...  # noqa: D102


def default_run_dir(mission: Mission) -> Path:
    """``runs/<mission>-<UTC timestamp>``."""
    return Path("runs") / f"{mission.id}-{time.strftime('%Y%m%d-%H%M%S', time.gmtime())}"


class Team:
    """The child processes of one run, and their orderly shutdown."""

    def __init__(self, run_dir: Path):
        self.logs = run_dir / "logs"
        self.logs.mkdir(parents=True, exist_ok=True)
        self.procs: dict[str, Forked] = {}

    def spawn(
        self, name: str, args: Sequence[str], env: dict[str, str], orphaned: int | None = None
    ) -> None:
        """Start ``cams ARGS`` as ``name`` (forked warm), its output in logs/<name>.log.

        ``orphaned``: the signal it takes if the launcher is gone (killed, say, by SIGKILL).
        """
        self.procs[name] = Forked(args, self.logs / f"{name}.log", env, orphaned)

    def stop(self, name: str, first: int | None = None) -> None:
        """End one process: optional signal ``first``, wait, then SIGTERM, then SIGKILL."""
        proc = self.procs[name]
        for sig in (first, signal.SIGTERM, signal.SIGKILL):
            if proc.poll() is not None:
                return
            if sig is not None:
                with contextlib.suppress(ProcessLookupError):
                    proc.send_signal(sig)
            with contextlib.suppress(subprocess.TimeoutExpired):
                proc.wait(GRACE)

    def report_exits(self, reported: set[str], killed: set[str], robots: list[str]) -> None:
        """Say once which robot, host or router process ended early, and where its log is."""
        for name, proc in self.procs.items():
            code = proc.poll()
            if name == "control" or name in reported or code is None:
                continue
            reported.add(name)
            why = "killed as asked (--kill)" if name in killed else f"exited with code {code}"
            what = "robot " if name in robots else ""
            print(
                f"cams run: {what}{name} {why}; its log: {self.logs / (name + '.log')}", flush=True
            )

    def early_exit(self, run_dir: Path, reported: set[str], robots: list[str]) -> str | None:
        """Why the run cannot begin: a child (not control) ended before the robots all joined.

        Mission control notes in meta.json when every robot has joined; a child
        gone before that would leave control waiting out its join timeout. The
        answer names the child, its exit code and the last lines of its log.
        """
        gone = [n for n, p in self.procs.items() if n != "control" and p.poll() is not None]
        if not gone or "joined" in run_meta(run_dir):
            return None
        name = gone[0]
        reported.add(name)
        what = "robot " if name in robots else ""
        log = self.logs / f"{name}.log"
        lines = "".join(f"\n    | {line}" for line in tail(log, TAIL))
        return (
            f"{what}{name} exited with code {self.procs[name].poll()} before joining; "
            f"the last lines of its log {log}:{lines or ' (empty)'}"
        )

    def close(self) -> None:
        """Make sure nothing is left running."""
        for name in self.procs:
            self.stop(name, signal.SIGKILL)


def run(
    mission: Mission,
    *,
    speed: float | None,
    run_dir: Path,
    faults: Sequence[Fault] = (),
    quiet: bool = False,
    watchers: Sequence[Watcher] = (),
    secure: Path | None = None,
    throwaway: bool = False,
    zenoh_config: Path | None = None,
    learn: Path | None = None,
    control_args: Sequence[str] = (),
    routers: int = 1,
    resume: bool = False,
    robots_per_process: int | str = AUTO,
    ros2_sim: bool = True,
) -> str:
    """Run ``mission`` with its robots' processes and print the summary.

    Returns ``"succeeded"``, ``"failed"`` (mission failed or timed out, or control
    faulted) or ``"interrupted"`` (Ctrl-C or SIGTERM to the launcher). Unless
    ``quiet``, a :class:`cams.runtime.live.LiveView` shows progress while it runs;
    ``watchers`` (e.g. a Foxglove server) are fed from the launcher's bus the same way.
    With ``secure`` (a ``cams secure init`` directory), or ``throwaway`` credentials
    made in ``run_dir/security``, every process joins with its own identity;
    ``zenoh_config`` is every process's base zenoh configuration.
    With ``learn`` (a learning file, :mod:`cams.team.learning`) the robots start
    from its experience and the run's performance samples are added to it.
    ``control_args`` are passed on to ``cams control`` (e.g. ``--ack-timeout``).
    With ``routers`` >= 2, that many ``cams router`` processes route apart from
    control (not with ``secure``: the access-control list lives in control's router).
    With ``resume``, ``run_dir`` holds the recording of a run whose control died:
    control rebuilds it (``cams control --resume``) and fresh robot processes are
    taken back with their last recorded states.
    With ``robots_per_process`` N >= 2 the robots run N to a ``cams host`` process;
    ``auto`` chooses for the fleet and the machine (:mod:`cams.runtime.hosting`).
    With ``ros2_sim``, every robot on the ``ros2`` driver gets a ``cams ros2-sim`` body,
    started before the robots; without, they drive whatever answers at their ``connect``.
    """
    check_faults(mission, faults, routers)  # ValueError before anything starts
    hosting = hosting_for(mission, robots_per_process)
    hosts, host_of = hosting.processes, hosting.host_of
    check_secure(routers, secure is not None or throwaway)
    run_dir.mkdir(parents=True, exist_ok=True)
    if throwaway:
        ids = [r.id for r in mission.robots] + [CONTROL_ID, OPERATOR_ID]
        secure = issue(run_dir / "security", mission.id, ids).root
    mtls = secure is not None and open_dir(secure).auth == "mtls"
    layout = Layout.loopback(routers, tls=mtls)
    zenoh_args = ["--zenoh-config", str(zenoh_config)] if zenoh_config is not None else []
    common = (["--secure", str(secure)] if secure is not None else []) + zenoh_args
    env = dict(os.environ)
    team = Team(run_dir)
    interrupted = False

    def on_signal(signum: int, frame: Any) -> None:
        nonlocal interrupted
        interrupted = True

    old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    wall0 = time.monotonic()
    bus = None
    pending = sorted(faults, key=lambda f: f.at)
    ending: list[tuple[float, Fault]] = []  # faults struck, with when they end
    view = None if quiet else LiveView(mission)
    views: list[Watcher] = ([] if view is None else [view]) + list(watchers)
    # with faults to strike or views to feed, control waits for our session before tick 1
    wait_args = ["--wait-for", OPERATOR_ID] if pending or views else []
    try:
        mission_file = str(mission.path)
        speed_args = ["--speed", "max" if speed == math.inf else f"{speed:g}"] if speed else []
        for i, name in enumerate(layout.names):  # routing first: everyone else joins it
            team.spawn(name, layout.router_args(i) + zenoh_args, env, signal.SIGTERM)
        team.spawn(
            "control",
            [
                "control",
                "--mission",
                mission_file,
                *layout.control_args(),
                "--resume" if resume else "--out",
                str(run_dir),
                *speed_args,
                *common,
                *control_args,
                *wait_args,
                "--processes",
                json.dumps(hosting.meta()),
            ],
            env,
            signal.SIGINT,  # a launcher gone ends the mission as Ctrl-C would
        )
        sims = ros2_sim_args(mission, layout.connect()) if ros2_sim else {}
        for name, args in sims.items():  # the bodies before the robots that drive them
            team.spawn(name, args + zenoh_args, env, signal.SIGTERM)
        learn_args = ["--learn", str(learn)] if learn is not None else []
        # on the field clock each robot's own clock keeps the pace
        wall = mission.file.mission.clock == "wall"
        paced = speed_args if wall else []
        timer = (Clock, State) if wall else (Clock,)  # the field clock: the newest state's t
        index = {r.id: i for i, r in enumerate(mission.robots)}
        for name, ids in hosts.items():
            which = ["--id", ids[0]] if name in ids else ["--ids", ",".join(ids)]
            team.spawn(
                name,
                [
                    "robot" if name in ids else "host",
                    "--mission",
                    mission_file,
                    *which,
                    *layout.robot_args(index[ids[0]]),
                    *common,
                ]
                + learn_args
                + paced,
                env,
                signal.SIGTERM,
            )
        print(
            f"cams run: {mission.id}: control and {len(mission.robots)} robot(s) in "
            f"{hosting.describe()} on "
            f"{layout.describe()}; {'resuming, ' if resume else ''}recording to {run_dir}"
            + (f"; identities from {secure}" if secure is not None else ""),
            flush=True,
        )
        control = team.procs["control"]
        robot_ids = [r.id for r in mission.robots]
        if wait_args:
            bus = _join(
                BusConfig(
                    mode="client",
                    connect=layout.connect(),
                    zenoh_config=zenoh_config,
                    security=secure,
                    identity=OPERATOR_ID if secure is not None else None,
                    connect_timeout=1.0,
                ),
                Keys(mission.id),
                lambda: control.poll() is None and not interrupted,
            )
        if bus is not None:
            if pending:
                bus.subscribe(bus.keys.state() if wall else bus.keys.clock())
            for v in views:
                v.subscribe(bus)
            bus.token(bus.keys.alive(OPERATOR_ID))  # what control waits for
        reported: set[str] = set()
        early: str | None = None  # a child that ended before joining: the run's end
        now = 0.0  # simulated time, as the clock (or on the field clock the robots) say
        while control.poll() is None:
            if (early := team.early_exit(run_dir, reported, robot_ids)) is not None:
                print(f"cams run: {early}", flush=True)
                team.stop("control", signal.SIGINT)
                break
            team.report_exits(
                reported,
                killed={f.robot for f in faults if f not in pending and f.kind == "kill"},
                robots=robot_ids,
            )
            if interrupted:
                team.stop("control", signal.SIGINT)
                break
            if bus is None:
                with contextlib.suppress(subprocess.TimeoutExpired):
                    control.wait(0.2)
                continue
            got = bus.poll(0.2)
            for v in views:
                v.feed(got)
                v.refresh()
            if got is not None and isinstance(got.message, timer) and got.message.t > now:
                now = got.message.t
                notes = []
                while pending and now >= pending[0].at:
                    fault = pending.pop(0)
                    done = inject(team, fault, bus, host_of)
                    notes.append(f"fault injected: {done} at t={now:.2f} s")
                    if STRIKES.get(fault.kind, (0, None))[1] is not None:
                        ending.append((now + (fault.arg or 0.0), fault))
                for end in [e for e in ending if now >= e[0] - 1e-9]:
                    ending.remove(end)
                    done = inject(team, end[1], bus, host_of, end=True)
                    notes.append(f"fault ended: {done} at t={now:.2f} s")
                for note in notes:
                    if view is not None:
                        view.say(f"cams run: {note}")  # above the live view, not into it
                    else:
                        print(f"cams run: {note}", flush=True)
                if not pending and not ending and not views:
                    bus.close()
                    bus = None
        for v in views:
            v.close()
        for _, fault in ending:  # let a robot still under a fault end by itself
            inject(team, fault, bus, host_of, end=True)
        for name in hosts:  # robots end by themselves on control/end
            team.stop(name)
        for name in sims:  # a robot's body after the robot (its last command is zero)
            team.stop(name, signal.SIGTERM)
        for name in layout.names:  # routing last: the robots' goodbyes travel on it
            team.stop(name, signal.SIGTERM)
        wall = time.monotonic() - wall0
        code = control.returncode
    finally:
        if bus is not None:
            bus.close()
        team.close()
        for s, handler in old.items():
            signal.signal(s, handler)
    if early is not None:  # control ended as on Ctrl-C: the recorded reason is the child's
        note_reason(run_dir, early.split(";")[0])
    print(report(run_dir, wall))
    if learn is not None:
        print(f"cams run: {learned(run_dir, mission, learn)}", flush=True)
    if interrupted:
        return "interrupted"
    return "succeeded" if code == 0 else "failed"


TOLD = NODE_KINDS  # kinds the node carries out itself (wheels, charge), on control/fault


def _join(config: BusConfig, keys: Keys, waiting: Callable[[], bool]) -> Bus | None:
    """Our session with the router(s) in ``config``, tried each second while ``waiting()`` holds.

    None if it stops holding first (control ended or we were interrupted): a
    blocking open could outlive a short mission and hang the launcher.
    """
    while waiting():
        with contextlib.suppress(BusRefused):
            return Bus(keys, config)
    return None


def inject(
    team: Team, fault: Fault, bus: Bus | None, host_of: dict[str, str], *, end: bool = False
) -> str:
    """Strike (or, with ``end``, end) one fault on its robot; what was done, for the console.

    Process faults are the signals of :data:`STRIKES`; the wheel faults of
    :data:`TOLD`, and every fault of a robot in a shared host (``host_of``: robot ->
    its host), go as a ``control/fault`` message naming robot and kind, its end as
    the same message again.
    """
    if fault.kind in TOLD or fault.robot in host_of:
        assert bus is not None, "told faults travel on the bus"
        bus.put(
            bus.keys.control("fault"), Control(sender=OPERATOR_ID, t=fault.at, reason=str(fault))
        )
        where = f" in {host_of[fault.robot]}" if fault.robot in host_of else ""
        return f"{fault}{' ended,' if end else ''} told to {fault.robot}{where}"
    sig = STRIKES[fault.kind][1 if end else 0]
    assert sig is not None, f"fault kind {fault.kind!r} has no end"
    with contextlib.suppress(ProcessLookupError):
        team.procs[fault.robot].send_signal(sig)
    name = (
        f"SIGRTMIN+{sig - signal.SIGRTMIN}" if sig >= signal.SIGRTMIN else signal.Signals(sig).name
    )
    return f"{name} to {fault.robot} ({fault})"


def learned(run_dir: Path, mission: Mission, path: Path) -> str:
    """Add the run's ``performance`` events to the learning file; what was learnt."""
    performance = Performance.load(path)
    keys, n = Keys(mission.id), 0
    for rec in read_recording(run_dir):
        with contextlib.suppress(ValueError):  # not an event, or malformed: not a sample
            if rec.payload is None or keys.kind_of(rec.key)[0] != "event":
                continue
            ev = decode("event", rec.payload)
            detail = (ev.detail if isinstance(ev, Event) else None) or {}
            ratio, kind = detail.get("ratio"), detail.get("key")
            if (
                getattr(ev, "event", "") == "performance"
                and isinstance(kind, str)
                and (isinstance(ratio, int | float))
            ):
                performance.sample(kind, ratio)
                n += 1
    performance.save(path)
    return f"learnt {n} sample(s); {path} now holds {len(performance.ratios)} kind(s)"
