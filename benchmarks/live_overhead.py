"""Cost of the live progress view: ``cams run`` with the view against ``--quiet``.

Run: ``python -m benchmarks.live_overhead [--mission FILE] [--repeats N] [--modes M,...]
[--robots-per-process N]``.

Each round runs the same seeded mission at ``--speed max`` three ways, in
rotating order so that drift of the machine falls on every mode alike:
``--quiet`` (the peer), the plain log view (stdout a pipe) and the terminal view
(stdout a pseudo-terminal, redrawn 4 times a second); ``foxglove`` is ``--quiet
--foxglove 0`` with a WebSocket viewer (in this process, so its CPU is not
counted) subscribed to every channel the server advertises. Two ratios against
``--quiet`` (1.00 means no cost; the target is ≥ 0.95, "a few per cent"):

- speed: simulated seconds per wall second, best of the rounds (the best run is
  the one least disturbed by other work on the machine);
- CPU: quiet CPU seconds / view CPU seconds of all the run's processes (launcher,
  control, robots or hosts, from ``/proc``), median of the rounds; on a loaded
  machine this is the steadier measure, as the mission is CPU-bound.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import pty
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

from benchmarks.scale import cpu_s, mission_pids

ROOT = Path(__file__).resolve().parent.parent
MODES = ("quiet", "log", "tty", "foxglove")
TARGET = {"foxglove": ">= 0.909 (<= 10 % extra CPU)"}  # the rest: >= 0.95


def _drain(fd: int) -> None:
    """Read a pty master until the child side closes (so the child never blocks)."""
    try:
        while os.read(fd, 65536):
            pass
    except OSError:  # EIO once every slave descriptor is closed
        pass


async def _view(url: str) -> None:
    """A Foxglove client subscribed to every advertised channel, until the server stops."""
    import websockets

    protocols = ["foxglove.websocket.v1", "foxglove.sdk.v1"]  # the SDK 0.30 speaks the second
    async with websockets.connect(url, subprotocols=protocols) as ws:
        n = 0
        try:
            async for frame in ws:
                if isinstance(frame, str) and json.loads(frame)["op"] == "advertise":
                    subs = []
                    for ch in json.loads(frame)["channels"]:
                        n += 1
                        subs.append({"id": n, "channelId": ch["id"]})
                    await ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
        except websockets.ConnectionClosed:
            return


def _watch(proc: subprocess.Popen[Any], mission: Path) -> float:
    """CPU seconds of every process of the run (its command line names ``mission``).

    Sampled from ``/proc`` until ``proc`` ends: robots forked from the warm server
    are no children of the launcher, so ``RUSAGE_CHILDREN`` would miss them.
    """
    cpu: dict[int, float] = {}  # per process: CPU seconds last seen
    while proc.poll() is None:
        for pid in mission_pids(mission).keys() - {os.getpid()}:  # not this process's viewer
            cpu[pid] = cpu_s(pid) or cpu.get(pid, 0.0)
        time.sleep(0.2)
    return sum(cpu.values())


def run_once(mission: Path, mode: str, per_process: int = 1) -> tuple[float, float, float]:
    """(wall seconds, CPU seconds, simulated seconds) of one ``cams run`` in ``mode``."""
    mission = mission.resolve()
    with tempfile.TemporaryDirectory() as tmp:
        cmd = [
            sys.executable,
            "-m",
            "cams.cli",
            "run",
            str(mission),
            "--speed",
            "max",
            "--out",
            tmp,
            "--robots-per-process",
            str(per_process),
        ] + (["--quiet"] if mode in ("quiet", "foxglove") else [])
        t0 = time.monotonic()
        readers = []
        if mode == "foxglove":
            proc = subprocess.Popen(
                [*cmd, "--foxglove", "0"], cwd=ROOT, stdout=subprocess.PIPE, text=True
            )
            assert proc.stdout is not None
            url = proc.stdout.readline().rsplit(" ", 1)[-1].strip()
            readers.append(threading.Thread(target=asyncio.run, args=(_view(url),), daemon=True))
            readers.append(threading.Thread(target=proc.stdout.read, daemon=True))
        elif mode == "tty":
            master, slave = pty.openpty()
            readers.append(threading.Thread(target=_drain, args=(master,), daemon=True))
            proc = subprocess.Popen(cmd, cwd=ROOT, stdout=slave, stderr=slave)
            os.close(slave)
        else:  # stdout not a terminal: the log view (or none, quiet)
            proc = subprocess.Popen(
                cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT
            )
        for reader in readers:
            reader.start()
        used = _watch(proc, mission)
        wall = time.monotonic() - t0
        for reader in readers:
            reader.join(30)
        if mode == "tty":
            os.close(master)
        summary = json.loads((Path(tmp) / "summary.json").read_text())
    return wall, used, float(summary["sim_time"])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--mission", type=Path, default=ROOT / "missions" / "quickstart.toml")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--modes", default=",".join(MODES), help="comma-separated, quiet first")
    ap.add_argument(
        "--robots-per-process", type=int, default=1, help="as cams run's (a fleet: 16 or 32)"
    )
    args = ap.parse_args()
    modes = tuple(args.modes.split(","))
    speed: dict[str, list[float]] = {m: [] for m in modes}
    cpu: dict[str, list[float]] = {m: [] for m in modes}
    for i in range(args.repeats):
        k = i % len(modes)
        order = modes[k:] + modes[:k]
        for mode in order:
            wall, used, sim = run_once(args.mission, mode, args.robots_per_process)
            speed[mode].append(sim / wall)
            cpu[mode].append(used)
            print(
                f"round {i + 1} {mode:<5} {sim:7.1f} s simulated in {wall:6.2f} s wall "
                f"({sim / wall:6.1f}x), {used:6.2f} s CPU",
                flush=True,
            )
    for mode in modes[1:]:
        best = max(speed[mode]) / max(speed["quiet"])
        steady = statistics.median(cpu["quiet"]) / statistics.median(cpu[mode])
        fast, peer = max(speed[mode]), max(speed["quiet"])
        used, base = statistics.median(cpu[mode]), statistics.median(cpu["quiet"])
        print(
            f"live view ({mode}) vs --quiet: speed ratio {best:.3f} (best {fast:.1f}x vs "
            f"{peer:.1f}x), CPU ratio {steady:.3f} (median {used:.2f} s vs {base:.2f} s, "
            f"{100 * (used / base - 1):+.1f} % CPU); target {TARGET.get(mode, 0.95)}"
        )


if __name__ == "__main__":
    main()
