"""The field loop: 8 ROS 2 robots on the wall clock, driven over rmw_zenoh against `cams ros2-sim`.

Each mission runs with ``cams run`` at speed 1, tick 0.1 s and 0.05 s: once on
the ``ros2`` driver (a ``cams ros2-sim`` body per robot) and once on ``sim``
(the peer: the same robots stepped in-process, on the same field clock). From
the robots' ``loop_timing`` events it prints, per robot, each quantum's
lateness against its deadline (p50/p99 over every tick, ms) and, on
``ros2``, the delay from each odometry sample's arrival to the ``cmd_vel`` that
answered it. Targets on 2 cores (issue "Real robots"): lateness p99 <= 10 ms
at 0.1 s, odometry -> command p99 <= 5 ms.

Then the PP path of the tracking benchmark's kind (across the quickstart
terrain, round its minefield) driven through ``ros2`` with 50 ms of odometry
latency (``cams ros2-sim --odom-latency 0.05``, started by this script,
``cams run --no-ros2-sim``): it must still arrive within ``goal_tolerance``.

    python benchmarks/field_loop.py [--robots 8] [--ticks 0.1,0.05] [--latency 0.05]
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from cams.net.messages import decode
from cams.net.record import read_recording
from cams.runtime.loop_timing import EDGES_MS

CAMS = [sys.executable, "-m", "cams.cli"]
HEAD = """
[mission]
id = "field-loop"
seed = 5
time_limit = 90.0
speed = 1.0
tick = {tick}
clock = "wall"

[terrain]
generator = "flat"
size = [64, 64]
resolution = 0.5

[alliance]
theta = 10.0
delta_slow = 0.05
delta_fast = 20.0
phi = 60.0
psi = 30.0
lambda = 200.0
rho = 2.0
tau = 3.0
"""


def team_mission(robots: int, tick: float, driver: str) -> str:
    """``robots`` robots in a row, each with a survey of its own lane: about 25 s each."""
    parts = [HEAD.format(tick=tick)]
    for i in range(robots):
        y = 2.0 + 3.5 * i
        parts.append(
            f'[[robots]]\nid = "r{i}"\nmodel = "atrv-mini"\nstart = [2.0, {y}, 0.0]\n'
            f'behaviors = ["survey"]\ndriver = "{driver}"\n'
            f'[[tasks]]\nid = "lane{i}"\nbehavior = "survey"\n'
            f"[tasks.params]\npoints = [[14.0, {y}], [24.0, {y + 1.0}]]\n"
        )
    return "\n".join(parts)


def events(out: Path, kind: str) -> list:
    """Every event of ``kind`` in a run's recording."""
    found = []
    for rec in read_recording(out):
        if rec.payload is not None and rec.key.endswith("/event"):
            ev = decode("event", rec.payload)
            if ev.event == kind:
                found.append(ev)
    return found


def quantile_bound(counts: np.ndarray, q: float) -> float:
    """The upper edge (ms) of the histogram bin holding quantile ``q`` (a bound, exact counts)."""
    k = int(np.searchsorted(np.cumsum(counts), q * counts.sum()))
    return float(EDGES_MS[k])


def timing(out: Path) -> dict[str, float]:
    """Over every robot and window: lateness and odometry → command p50/p99 bounds, max (ms)."""
    hist = {"late": np.zeros(len(EDGES_MS)), "odom_to_cmd": np.zeros(len(EDGES_MS))}
    worst = dict.fromkeys(hist, 0.0)
    for ev in events(out, "loop_timing"):
        for name in hist:
            if f"{name}_hist" in ev.detail:
                hist[name] += ev.detail[f"{name}_hist"]
                worst[name] = max(worst[name], ev.detail[f"{name}_max_ms"])
    found = {}
    for name, counts in hist.items():
        if counts.sum():
            found[f"{name}_p50"] = quantile_bound(counts, 0.50)
            found[f"{name}_p99"] = quantile_bound(counts, 0.99)
            found[f"{name}_max"] = worst[name]
    return found


def run(mission: Path, out: Path, *extra: str) -> dict:
    subprocess.run(
        [*CAMS, "run", str(mission), "--out", str(out), "--quiet", *extra],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        check=False,
    )
    return json.loads((out / "summary.json").read_text())


def team(args: argparse.Namespace, tmp: Path) -> None:
    print(f"{args.robots} robots, wall clock at speed 1; ms over every robot's ticks")
    print("(p50/p99: the upper edge of the histogram bin holding it)")
    print(f"{'tick':>6} {'driver':<6} {'result':<10} {'late p50':>9} {'p99':>6} {'max':>7}", end="")
    print(f" {'odom>cmd p50':>13} {'p99':>6} {'max':>7} {'late p99 vs sim':>16}")
    for tick in map(float, args.ticks.split(",")):
        peer = None
        for driver in ("sim", "ros2"):
            mission = tmp / f"team-{driver}-{tick}.toml"
            mission.write_text(team_mission(args.robots, tick, driver))
            out = tmp / f"run-{driver}-{tick}"
            result = run(mission, out)["result"]
            t = timing(out)
            ratio = "" if peer is None else f"{t['late_p99'] / peer:.2f}x"
            peer = t["late_p99"] if peer is None else peer
            print(f"{tick:>6g} {driver:<6} {result:<10} {t['late_p50']:>9g}", end="")
            print(f" {t['late_p99']:>6g} {t['late_max']:>7.1f}", end="")
            a50, a99, amax = (t.get(f"odom_to_cmd_{k}", math.nan) for k in ("p50", "p99", "max"))
            print(f" {a50:>13g} {a99:>6g} {amax:>7.1f} {ratio:>16}")


PATH_MISSION = """
[mission]
id = "field-path"
seed = 7
time_limit = 120.0
speed = 1.0
tick = 0.1
clock = "wall"

[terrain]
generator = "mars"
size = [64, 64]
resolution = 0.5

[terrain.mars]
relief = 0.6
craters = 2
crater_radius = [2.0, 4.0]
boulders = 8
boulder_radius = [0.2, 0.4]
boulder_height = 0.3

[[prohibited]]
id = "minefield"
shape = "circle"
center = [16.0, 16.0]
radius = 3.0

[planner]
alpha1 = 0.01
delta = 1.5

[[robots]]
id = "atrv"
model = "atrv-mini"
start = [3.0, 3.0, 0.0]
behaviors = ["path_planner"]
driver = "ros2"

[[tasks]]
id = "cross"
behavior = "path_planner"
goal = [26.0, 26.0, 1.5708]
"""


def latency_path(args: argparse.Namespace, tmp: Path) -> None:
    mission = tmp / "path.toml"
    mission.write_text(PATH_MISSION)
    out = tmp / "run-path"
    launcher = subprocess.Popen(
        [*CAMS, "run", str(mission), "--out", str(out), "--quiet", "--no-ros2-sim"],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    assert launcher.stdout is not None
    first = launcher.stdout.readline()
    endpoint = first.split(" on ")[1].split(";")[0]
    sim = subprocess.Popen(
        [*CAMS, "ros2-sim", "--mission", str(mission), "--id", "atrv", "--connect", endpoint]
        + ["--odom-latency", str(args.latency)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        launcher.communicate(timeout=300)
    finally:
        sim.terminate()
        sim.wait(30)
        if launcher.poll() is None:
            launcher.kill()
    result = json.loads((out / "summary.json").read_text())["result"]
    arrived = events(out, "arrived")
    miss = arrived[-1].detail["distance"] if arrived else math.nan
    print(
        f"PP path through ros2 with {1e3 * args.latency:g} ms odometry latency: {result}, "
        f"stopped {100 * miss:.1f} cm from the goal (goal_tolerance 5 cm)"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--robots", type=int, default=8)
    parser.add_argument("--ticks", default="0.1,0.05")
    parser.add_argument("--latency", type=float, default=0.05)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        team(args, Path(tmp))
        latency_path(args, Path(tmp))


if __name__ == "__main__":
    main()
