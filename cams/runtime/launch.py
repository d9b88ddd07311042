"""The launcher behind ``cams run``: mission control plus one process per robot, supervised.

Every process is a plain subprocess (``python -m cams.cli ...``) in its own
session, so a Ctrl-C in the terminal reaches only the launcher, which then shuts
the team down in order: mission control first (it writes the summary and tells
the robots to end), then each robot, escalating from waiting to SIGTERM to
SIGKILL. Control listens on a free loopback port and the robots connect to it.
The launcher opens its own zenoh session, after spawning, only to inject faults
(``--fault ROBOT@SECONDS:KIND[:ARG]``, :mod:`cams.runtime.faults`, strikes when the
simulated clock reaches it) and to show progress. Each kind is carried out by
the signals in :data:`STRIKES`: one when it strikes, one when its DURATION is
over (robot-side kinds by :mod:`cams.runtime.robot_faults`).
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import IO, Any

from cams.config.mission import Mission
from cams.net.bus import Bus, BusConfig, Keys, free_endpoint
from cams.net.messages import Clock
from cams.net.record import SUMMARY, read_meta
from cams.runtime.faults import Fault
from cams.runtime.live import LiveView
from cams.runtime.robot_faults import SIGNALS

GRACE = 10.0  # wall seconds a process gets to end by itself before SIGTERM, then SIGKILL

#: fault kind -> (signal when it strikes, signal when its DURATION is over, or None)
STRIKES: dict[str, tuple[int, int | None]] = {
    "kill": (signal.SIGKILL, None),
    "hang": (signal.SIGSTOP, signal.SIGCONT),
    **{kind: (sig, sig) for kind, sig in SIGNALS.items()},  # freeze, mute, partition
}


def default_run_dir(mission: Mission) -> Path:
    """``runs/<mission>-<UTC timestamp>``."""
    return Path("runs") / f"{mission.id}-{time.strftime('%Y%m%d-%H%M%S', time.gmtime())}"


class Team:
    """The child processes of one run, and their orderly shutdown."""

    def __init__(self, run_dir: Path):
        self.logs = run_dir / "logs"
        self.logs.mkdir(parents=True, exist_ok=True)
        self.procs: dict[str, subprocess.Popen[bytes]] = {}
        self._files: list[IO[bytes]] = []

    def spawn(self, name: str, args: Sequence[str], env: dict[str, str] | None = None) -> None:
        """Start ``python -m cams.cli ARGS`` as ``name``, its output in logs/<name>.log."""
        out = open(self.logs / f"{name}.log", "wb")  # noqa: SIM115 (closed in close)
        self._files.append(out)
        self.procs[name] = subprocess.Popen(
            [sys.executable, "-m", "cams.cli", *args],
            stdout=out,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
            start_new_session=True,
            env=env,
        )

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

    def report_exits(self, reported: set[str], killed: set[str]) -> None:
        """Say once which robot process ended early, and where its log is."""
        for name, proc in self.procs.items():
            code = proc.poll()
            if name == "control" or name in reported or code is None:
                continue
            reported.add(name)
            why = "killed as asked (--kill)" if name in killed else f"exited with code {code}"
            print(
                f"cams run: robot {name} {why}; its log: {self.logs / (name + '.log')}", flush=True
            )

    def close(self) -> None:
        """Make sure nothing is left running, and close the log files."""
        for name in self.procs:
            self.stop(name, signal.SIGKILL)
        for f in self._files:
            f.close()


def run(
    mission: Mission,
    *,
    speed: float | None,
    run_dir: Path,
    faults: Sequence[Fault] = (),
    extra_env: dict[str, str] | None = None,
    quiet: bool = False,
    control_args: Sequence[str] = (),
) -> str:
    """Run ``mission`` with one process per robot and print the summary.

    Returns ``"succeeded"``, ``"failed"`` (mission failed or timed out, or control
    faulted) or ``"interrupted"`` (Ctrl-C or SIGTERM to the launcher). Unless
    ``quiet``, a :class:`cams.runtime.live.LiveView` shows progress while it runs.
    ``control_args`` are passed on to ``cams control`` (e.g. ``--ack-timeout``).
    """
    for f in faults:
        mission.robot(f.robot)  # KeyError names an unknown robot before anything starts
    run_dir.mkdir(parents=True, exist_ok=True)
    endpoint = free_endpoint()
    env = {**os.environ, **(extra_env or {})}
    team = Team(run_dir)
    interrupted = False

    def on_signal(signum: int, frame: Any) -> None:
        nonlocal interrupted
        interrupted = True

    old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    wall0 = time.monotonic()
    bus = None
    try:
        mission_file = str(mission.path)
        speed_args = ["--speed", "max" if speed == math.inf else f"{speed:g}"] if speed else []
        team.spawn(
            "control",
            [
                "control",
                "--mission",
                mission_file,
                "--listen",
                endpoint,
                "--out",
                str(run_dir),
                *speed_args,
                *control_args,
            ],
            env,
        )
        for r in mission.robots:
            team.spawn(
                r.id, ["robot", "--mission", mission_file, "--id", r.id, "--connect", endpoint], env
            )
        print(
            f"cams run: {mission.id}: control and {len(mission.robots)} robot(s) on "
            f"{endpoint}; recording to {run_dir}",
            flush=True,
        )
        pending = sorted(faults, key=lambda f: f.at)
        ending: list[tuple[float, Fault]] = []  # faults struck, with when they end
        view = None if quiet else LiveView(mission)
        if pending or view is not None:
            bus = Bus(Keys(mission.id), BusConfig(mode="client", connect=(endpoint,)))
            if pending:
                bus.subscribe(bus.keys.clock())
            if view is not None:
                view.subscribe(bus)
        control = team.procs["control"]
        reported: set[str] = set()
        while control.poll() is None:
            team.report_exits(
                reported, killed={f.robot for f in faults if f not in pending and f.kind == "kill"}
            )
            if interrupted:
                team.stop("control", signal.SIGINT)
                break
            if bus is None:
                with contextlib.suppress(subprocess.TimeoutExpired):
                    control.wait(0.2)
                continue
            got = bus.poll(0.2)
            if view is not None:
                view.feed(got)
                view.refresh()
            if got is not None and isinstance(got.message, Clock):
                now = got.message.t
                notes = []
                while pending and now >= pending[0].at:
                    fault = pending.pop(0)
                    notes.append(f"fault injected: {inject(team, fault)} at t={now:.2f} s")
                    if STRIKES[fault.kind][1] is not None:
                        ending.append((now + (fault.arg or 0.0), fault))
                for end in [e for e in ending if now >= e[0] - 1e-9]:
                    ending.remove(end)
                    notes.append(f"fault ended: {inject(team, end[1], end=True)} at t={now:.2f} s")
                for note in notes:
                    if view is not None:
                        view.say(f"cams run: {note}")  # above the live view, not into it
                    else:
                        print(f"cams run: {note}", flush=True)
                if not pending and not ending and view is None:
                    bus.close()
                    bus = None
        if view is not None:
            view.close()
        for _, fault in ending:  # let a robot still under a fault end by itself
            inject(team, fault, end=True)
        for r in mission.robots:  # robots end by themselves on control/end
            team.stop(r.id)
        wall = time.monotonic() - wall0
        code = control.returncode
    finally:
        if bus is not None:
            bus.close()
        team.close()
        for s, handler in old.items():
            signal.signal(s, handler)
    print(report(run_dir, wall))
    if interrupted:
        return "interrupted"
    return "succeeded" if code == 0 else "failed"


def inject(team: Team, fault: Fault, *, end: bool = False) -> str:
    """Strike (or, with ``end``, end) one fault on its robot's process; what was done."""
    sig = STRIKES[fault.kind][1 if end else 0]
    assert sig is not None, f"fault kind {fault.kind!r} has no end"
    with contextlib.suppress(ProcessLookupError):
        team.procs[fault.robot].send_signal(sig)
    name = (
        f"SIGRTMIN+{sig - signal.SIGRTMIN}" if sig >= signal.SIGRTMIN else signal.Signals(sig).name
    )
    return f"{name} to {fault.robot} ({fault})"


def report(run_dir: Path, wall: float) -> str:
    """The readable summary of a finished run (or why there is none)."""
    path = run_dir / SUMMARY
    try:
        meta = read_meta(run_dir)
    except (OSError, ValueError):
        meta = {}
    truncated = meta.get("truncated") or _full_disk(run_dir)
    if not path.is_file():
        why = f" (the recording is truncated: {truncated})" if truncated else ""
        return f"cams run: no summary was written{why}; see the logs in {run_dir / 'logs'}"
    s = json.loads(path.read_text())
    rate = s["sim_time"] / wall if wall > 0 else math.inf
    lines = [
        f"mission {s['mission']}: {s['result']} at t={s['sim_time']:.1f} s simulated "
        f"({wall:.1f} s wall, {rate:.0f}x real time)",
        f"  reason: {meta.get('reason', 'unknown')}",
        "  tasks:",
    ]
    for t in s["tasks"]:
        span = (
            f"{t['started']:.1f}-{t['finished']:.1f} s"
            if t["finished"] is not None
            else f"started {t['started']:.1f} s"
            if t["started"] is not None
            else "not started"
        )
        state = "done" if t["done"] else f"{100 * t['progress']:.0f}%"
        lines.append(
            f"    {t['id']:<16} {t['behavior']:<14} {state:<5} "
            f"by {t['done_by'] or '-':<10} {span:<18} held by {' -> '.join(t['holders'])}"
        )
    lines.append("  robots:")
    for r in s["robots"]:
        pose = (
            "(" + ", ".join(f"{v:.1f}" for v in r["final_pose"]) + ")" if r["final_pose"] else "-"
        )
        clearance = f"{r['min_clearance']:.2f} m" if r["min_clearance"] is not None else "-"
        lines.append(
            f"    {r['id']:<10} {'alive' if r['alive'] else 'DEAD':<5} "
            f"{r['distance']:7.1f} m {r['energy'] / 1000:8.2f} kJ "
            f"replans {r['replans']:<3} takeovers {r['takeovers']:<3} "
            f"final pose {pose}  min clearance {clearance}"
        )
    m = s["messages"]
    lines.append(
        f"  messages: {m['sent']} sent, {m['received']} received, "
        f"{m['dropped_malformed']} malformed dropped"
    )
    if truncated:
        lines.append(f"  recording: TRUNCATED: {truncated}")
    lines.append(f"  run directory: {run_dir}")
    return "\n".join(lines)


def _full_disk(run_dir: Path) -> str | None:
    """Why the run directory's disk cannot take more (None if it still has room)."""
    try:
        free = shutil.disk_usage(run_dir).free
    except OSError:
        return None
    return f"no space left on the disk of {run_dir} ({free} bytes free)" if free < 65536 else None
