"""Routing layouts: the quickstart's clock loop with control as the router, one router apart,
and two routers apart (``cams run --routers 2``), in alternating rounds.

Run: ``python benchmarks/routers.py [--rounds N]``. Each figure is simulated seconds
per wall second of the clock loop (control/start to control/end, without process
start-up), and each layout's ratio against control-as-the-router measured in the
same round. One router apart is what ``--routers 1`` would be if it did not mean
control is the router; it is started here by hand as a deployment would
(``cams router``, then ``cams control --connect``, robots ``--connect``).
"""

from __future__ import annotations

import argparse
import json
import signal
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

from benchmarks.bus import ROOT, mission
from cams.config.mission import load_mission
from cams.net.bus import free_endpoint
from cams.net.record import read_recording

CAMS = [sys.executable, "-m", "cams.cli"]


def one_router_apart(path: Path) -> dict[str, float]:
    """The quickstart on one ``cams router``, control and robots its clients."""
    ep = free_endpoint()
    robots = [r.id for r in load_mission(path).robots]
    with tempfile.TemporaryDirectory() as tmp:
        router = subprocess.Popen([*CAMS, "router", "--listen", ep], stdout=subprocess.DEVNULL)
        try:
            control = subprocess.Popen(
                [*CAMS, "control", "--mission", str(path), "--connect", ep, "--out", tmp]
                + ["--speed", "max"],
                stdout=subprocess.DEVNULL,
            )
            team = [
                subprocess.Popen(
                    [*CAMS, "robot", "--mission", str(path), "--id", r, "--connect", ep],
                    stdout=subprocess.DEVNULL,
                )
                for r in robots
            ]
            code = control.wait(600)
            for p in team:
                p.wait(60)
        finally:
            router.send_signal(signal.SIGTERM)
            router.wait(60)
        summary = json.loads((Path(tmp) / "summary.json").read_text())
        stamps = {
            r.key.rsplit("/", 1)[-1]: r.received
            for r in read_recording(Path(tmp))
            if "/control/" in r.key
        }
    loop = stamps["end"] - stamps["start"]
    return {
        "exit": code,
        "result": summary["result"],
        "loop_s": loop,
        "loop_speed": summary["sim_time"] / loop,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=1)
    ap.add_argument("--mission", type=Path, default=ROOT / "missions" / "quickstart.toml")
    args = ap.parse_args()
    layouts = {
        "control is the router": lambda: mission(args.mission),
        "one router apart": lambda: one_router_apart(args.mission),
        "two routers apart": lambda: mission(args.mission, "--routers", "2"),
    }
    ratios: dict[str, list[float]] = {name: [] for name in layouts}
    for i in range(args.rounds):
        order = list(layouts) if i % 2 == 0 else list(reversed(layouts))
        got = {name: layouts[name]() for name in order}
        base = got["control is the router"]["loop_speed"]
        for name, r in got.items():
            ratios[name].append(r["loop_speed"] / base)
            print(
                f"round {i + 1}: {name}: {r['result']} (exit {r['exit']}), clock loop "
                f"{r['loop_s']:.1f} s wall = {r['loop_speed']:.0f}x real time, "
                f"{ratios[name][-1]:.2f} of control-as-router"
            )
    for name, rs in ratios.items():
        print(
            f"{name}: speed ratio against control as the router, median {statistics.median(rs):.2f}"
        )


if __name__ == "__main__":
    main()
