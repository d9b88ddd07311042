"""Traffic: seeded crowded missions run with solid robots and with ghosts, in the same run.

Four kinds of crowd, each generated for 8 to 32 robots on flat ground:

- ``dump``: every robot drops at a shared dump (its own point on the dump's edge) and leaves;
- ``pass``: two groups either side of a wall swap sides through one narrow gap;
- ``corridors``: one-robot-wide corridors, each with a passing bay, driven from both ends;
- ``crossing``: robots on a ring, each straight across to the far side.

Each robot's task starts half a metre ahead of it, so each takes its own.

Each mission runs twice with ``cams run --speed max``: as shipped (robots avoid
each other) and with ``CAMS_TRAFFIC=ghost`` (bodies pass through each other; the
peer). Prints contacts (target 0) and deadlocks (``deadlock`` events, target 0)
of the solid run, the ghosts' contacts (how crowded the mission is), and the
makespan ratio solid / ghost (target <= 1.15, issue "Robots are solid").

    python benchmarks/traffic.py [--sizes 8,16,32] [--kinds dump,pass,corridors,crossing]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
from pathlib import Path

from cams.net.messages import decode
from cams.net.record import read_recording

ROOT = Path(__file__).resolve().parent.parent
KINDS = ("dump", "pass", "corridors", "crossing")

HEADER = """
[mission]
id = "{id}"
seed = {seed}
time_limit = {limit}
stranded_grace = {limit}
tick = 0.1

[terrain]
generator = "flat"
size = [{rows}, {cols}]
resolution = 0.5

[planner]
epsilon = 0.5
tau = 0.3
delta = 0.5

[alliance]
theta = 1.0
delta_fast = 5.0
delta_slow = 0.1
phi = {patience}
psi = {patience}
lambda = {patience}
"""


def header(mission_id: str, rows: int, cols: int, limit: float = 1500.0, seed: int = 1) -> str:
    """A flat site's mission header; ALLIANCE patient enough that nobody takes over a drive."""
    return HEADER.format(
        id=mission_id, seed=seed, limit=limit, rows=rows, cols=cols, patience=2 * limit
    )


def wall(zid: str, x0: float, y0: float, x1: float, y1: float) -> str:
    return (
        f'[[prohibited]]\nid = "{zid}"\nshape = "polygon"\n'
        f"points = [[{x0}, {y0}], [{x1}, {y0}], [{x1}, {y1}], [{x0}, {y1}]]\n"
    )


def _robot(rid: str, start: tuple[float, float, float]) -> str:
    x, y, th = start
    return (
        f'[[robots]]\nid = "{rid}"\nmodel = "atrv-mini"\nstart = [{x:.2f}, {y:.2f}, {th:.3f}]\n'
        'behaviors = ["survey"]\n'
    )


def _survey(tid: str, points: list[tuple[float, float]]) -> str:
    pts = ", ".join(f"[{x:.2f}, {y:.2f}]" for x, y in points)
    return f'[[tasks]]\nid = "{tid}"\nbehavior = "survey"\nparams = {{ points = [{pts}] }}\n'


def _binding(start: tuple[float, float, float]) -> tuple[float, float]:
    """A point just ahead of a robot's start: its own task begins there, so each takes its own."""
    x, y, th = start
    return x + 0.5 * math.cos(th), y + 0.5 * math.sin(th)


def crowd(kind: str, n: int, seed: int) -> str:
    """The mission text of one crowd: ``n`` robots, one survey task each."""
    starts: list[tuple[float, float, float]] = []
    ways: list[list[tuple[float, float]]] = []  # each robot's points after its binding one
    zones: list[str] = []
    if kind == "dump":
        spread = max(2.5, 1.8 * n / (2 * math.pi))  # drop points 1.8 m apart round the dump
        side = 2 * (spread + 4.0 + 1.6 * n / math.pi) + 8.0
        c = side / 2
        for i in range(n):
            a = 2 * math.pi * i / n
            r = side / 2 - 3.0
            starts.append((c + r * math.cos(a), c + r * math.sin(a), a + math.pi))
            drop = (c + spread * math.cos(a + 0.5), c + spread * math.sin(a + 0.5))
            ways.append([drop, (c + r * math.cos(a + 0.3), c + r * math.sin(a + 0.3))])
        rows = cols = int(side / 0.5)
    elif kind == "pass":
        height = 3.0 * ((n + 1) // 2) + 6.0
        mid = height / 2
        zones = [
            wall("south", 19.0, 0.0, 21.0, mid - 1.5),
            wall("north", 19.0, mid + 1.5, 21.0, height),
        ]
        for i in range(n):
            west = i % 2 == 0
            y = 3.0 + 3.0 * (i // 2)
            starts.append((4.0, y, 0.0) if west else (36.0, y, math.pi))
            ways.append([(34.0 if west else 6.0, height - y)])
        rows, cols = int(height / 0.5), 80
    elif kind == "corridors":
        lanes = max(1, n // 2)
        height = 8.0 * lanes  # corridors from x = 6 to 38, open ground at both ends
        for k in range(lanes):
            y = 8.0 * k + 4.0
            zones += [
                wall(f"s{k}", 6.0, y - 4.0, 38.0, y - 1.0),
                wall(f"nw{k}", 6.0, y + 1.0, 20.0, y + 4.0),
                wall(f"ne{k}", 24.0, y + 1.0, 38.0, y + 4.0),
                wall(f"bay{k}", 20.0, y + 3.5, 24.0, y + 4.0),
            ]
            starts += [(2.0, y, 0.0), (42.0, y, math.pi)]
            ways += [[(42.0, y)], [(2.0, y)]]
        rows, cols = int(height / 0.5), 88
    elif kind == "crossing":
        radius = max(8.0, 1.8 * n / math.pi)
        side = 2 * radius + 8.0
        c = side / 2
        for i in range(n):
            a = 2 * math.pi * i / n
            starts.append((c + radius * math.cos(a), c + radius * math.sin(a), a + math.pi))
            far = radius - 2.5  # short of the robot opposite's start
            ways.append([(c - far * math.cos(a), c - far * math.sin(a))])
        rows = cols = int(side / 0.5)
    else:
        raise ValueError(f"unknown crowd {kind!r}; known: {', '.join(KINDS)}")
    parts = [header(f"{kind}-{n}", rows, cols, seed=seed), *zones]
    for i, (start, way) in enumerate(zip(starts, ways, strict=True)):
        parts += [_robot(f"r{i}", start), _survey(f"t{i}", [_binding(start), *way])]
    return "\n".join(parts)


def run(mission: Path, out: Path, ghost: bool, per_process: int) -> dict:
    """One ``cams run``: its summary, with the deadlock events counted."""
    env = {**os.environ, "CAMS_TRAFFIC": "ghost" if ghost else "on"}
    args = [sys.executable, "-m", "cams.cli", "run", str(mission), "--out", str(out), "--speed"]
    args += ["max", "--quiet", "--robots-per-process", str(per_process)]
    subprocess.run(args, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, check=False)
    summary = json.loads((out / "summary.json").read_text())
    summary["deadlocks"] = sum(
        1
        for rec in read_recording(out)
        if rec.payload is not None
        and rec.key.endswith("/event")
        and decode("event", rec.payload).event == "deadlock"
    )
    return summary


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--sizes", default="8,16,32")
    parser.add_argument("--kinds", default=",".join(KINDS))
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args()
    print(
        f"{'mission':<16}{'result':<11}{'contacts':>9}{'deadlocks':>10}"
        f"{'ghost contacts':>15}{'makespan':>10}{'ghosts':>8}{'ratio':>7}"
    )
    with tempfile.TemporaryDirectory() as tmp:
        for kind in args.kinds.split(","):
            for n in map(int, args.sizes.split(",")):
                mission = Path(tmp) / f"{kind}-{n}.toml"
                mission.write_text(crowd(kind, n, args.seed))
                per = 1 if n <= 8 else 8
                solid = run(mission, Path(tmp) / f"{kind}-{n}-solid", False, per)
                ghost = run(mission, Path(tmp) / f"{kind}-{n}-ghost", True, per)
                ratio = solid["sim_time"] / ghost["sim_time"] if ghost["sim_time"] else math.nan
                print(
                    f"{kind + '-' + str(n):<16}{solid['result']:<11}{solid['collisions']:>9}"
                    f"{solid['deadlocks']:>10}{ghost['collisions']:>15}"
                    f"{solid['sim_time']:>9.1f}s{ghost['sim_time']:>7.1f}s{ratio:>7.2f}",
                    flush=True,
                )


if __name__ == "__main__":
    main()
