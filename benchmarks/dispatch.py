"""Dispatch at run time: ALLIANCE taking up tasks as they arrive, against an online auction.

    python benchmarks/dispatch.py            # 16 robots, an hour of mission time, 3 seeds
    python benchmarks/dispatch.py --quick    # 1 seed

An open mission of 16 robots on a flat 100 m site; tasks arrive at random (a
Poisson process, seeded) for an hour of mission time, each at a random place with
a random amount of work, as ``cams task add`` dispatches them. Every (robot, task)
duration is the robot's drive from its start to the task's place at its top speed
plus the work (as ``benchmarks/allocation.py``'s durations, from the start poses).
Then, fed the same arrivals:

- **alliance**: the in-process team (:class:`cams.team.teamsim.TeamSim`, the real
  engine with L-ALLIANCE and the ALLIANCE defaults), each arrival a new behaviour
  set on every robot (:meth:`cams.team.priority.Priorities.add_set`, as a robot does
  on ``control/tasks``);
- **auction**: the peer, ``benchmarks/allocation.py``'s centralized greedy auction
  run online: each task, as it arrives, goes to the robot that would finish it
  earliest after its queue (Open-RMF's dispatcher).

Printed per seed and overall: tasks completed per hour, mean and p95 wait from
dispatch to ``underway`` (the first tick a robot holds it), the tasks never taken
up (starved) by the end, and the ratio of ALLIANCE's mean wait to the auction's
(target: at most 1.25, no task starved). Not run in CI: a speed target.
"""

from __future__ import annotations

import argparse
import math
import random
import statistics
import tempfile
import time
from pathlib import Path

from cams.config.alliance import AllianceParams
from cams.config.mission import load_mission
from cams.team.teamsim import SimTask, TeamSim

ROBOTS = 16
SITE = 100.0  # m, a square
HOUR = 3600.0
RATE = 0.11  # arrivals a second: about 75 % of the team's capacity at these durations
WORK = (20.0, 120.0)  # s of work at the task's place, uniform
TICK = 1.0
V = 1.0  # m/s, the robots' top speed for the drive to a task


def mission_text(seed: int) -> str:
    """An open mission of ROBOTS robots and one task (the rest arrive)."""
    rng = random.Random(seed)
    lines = [
        f'[mission]\nid = "dispatch{seed}"\nseed = {seed}\ntime_limit = {2 * HOUR}\nend = "open"\n',
        '[terrain]\ngenerator = "flat"\nsize = [51, 51]\nresolution = 2.0\n',
    ]
    for i in range(ROBOTS):
        x, y = rng.uniform(5, SITE - 5), rng.uniform(5, SITE - 5)
        lines.append(
            f'[[robots]]\nid = "r{i}"\nmodel = "atrv-mini"\nstart = [{x:.1f}, {y:.1f}, 0.0]\n'
            'behaviors = ["path_planner"]\n'
        )
    lines.append('[[tasks]]\nid = "t0"\nbehavior = "path_planner"\ngoal = [50.0, 50.0, 0.0]\n')
    return "\n".join(lines)


def arrivals(seed: int) -> list[tuple[float, str, tuple[float, float], float]]:
    """(time, id, place, work) of each task arriving within the hour (Poisson, seeded)."""
    rng = random.Random(seed * 7919 + 1)
    out, t = [], 0.0
    while (t := t + rng.expovariate(RATE)) < HOUR:
        place = (rng.uniform(5, SITE - 5), rng.uniform(5, SITE - 5))
        out.append((round(t), f"d{len(out)}", place, rng.uniform(*WORK)))
    return out


def durations(starts: dict[str, tuple[float, float]], coming: list) -> dict[tuple[str, str], float]:
    """Seconds each robot needs for each task: the drive from its start, then the work."""
    return {
        (r, tid): math.dist(xy, place) / V + work
        for r, xy in starts.items()
        for _, tid, place, work in coming
    }


def auction(coming: list, robots: list[str], d: dict) -> dict[str, float]:
    """Online greedy auction: each task to the robot that finishes it first; its start."""
    free = dict.fromkeys(robots, 0.0)
    start = {}
    for at, tid, _, _ in coming:
        best = min(robots, key=lambda r: (max(free[r], at) + d[r, tid], r))
        start[tid] = max(free[best], at)
        free[best] = start[tid] + d[best, tid]
    return start


def alliance(coming: list, robots: list[str], d: dict, until: float) -> dict[str, float]:
    """The engines, each arrival a new set on every robot; the first tick one holds each."""
    params = AllianceParams()
    first = SimTask("t0", 0.0)  # done before anyone looks: an open mission's placeholder
    sim = TeamSim(
        {r: {"t0": params} for r in robots},
        [first],
        tick=TICK,
        durations=d,
        estimates=True,
        arrivals=[
            (at, SimTask(tid, max(d[r, tid] for r in robots)), dict.fromkeys(robots, params))
            for at, tid, _, _ in coming
        ],
    )
    for e in sim.engines.values():
        e.record_progress("t0", 1.0)
    run = sim.run(until)
    start: dict[str, float] = {}
    for a in run.trace:
        if a.task is not None and a.task not in start:
            start[a.task] = a.time
    return start


def stats(coming: list, start: dict[str, float], d: dict, robots: list[str]) -> dict[str, float]:
    """Completed in the hour, mean and p95 wait, starved (never underway)."""
    waits = sorted(start[tid] - at for at, tid, _, _ in coming if tid in start)
    done = sum(
        1
        for at, tid, _, _ in coming
        if tid in start and start[tid] + min(d[r, tid] for r in robots) <= HOUR
    )
    p95 = waits[min(len(waits) - 1, int(0.95 * len(waits)))] if waits else math.nan
    return {
        "done": done,
        "mean": statistics.fmean(waits) if waits else math.nan,
        "p95": p95,
        "starved": len(coming) - len(waits),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="one seed instead of three")
    args = parser.parse_args()
    seeds = range(1 if args.quick else 3)
    ratios, starved, tic = [], 0, time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        for seed in seeds:
            path = Path(tmp) / f"dispatch{seed}.toml"
            path.write_text(mission_text(seed))
            mission = load_mission(path)  # a valid open mission: the robots' start poses
            robots = [r.id for r in mission.robots]
            starts = {r.id: (r.start[0], r.start[1]) for r in mission.robots}
            coming = arrivals(seed)
            d = durations(starts, coming)
            peer = stats(coming, auction(coming, robots, d), d, robots)
            ours = stats(coming, alliance(coming, robots, d, 1.5 * HOUR), d, robots)
            ratio = ours["mean"] / peer["mean"] if peer["mean"] > 0 else math.inf
            ratios.append(ratio)
            starved += int(ours["starved"])
            for name, s in (("auction", peer), ("alliance", ours)):
                print(
                    f"seed {seed}: {name:>8}: {len(coming)} arrivals, {s['done']:.0f} completed "
                    f"in the hour, wait mean {s['mean']:6.1f} s p95 {s['p95']:6.1f} s, "
                    f"{s['starved']:.0f} starved",
                    flush=True,
                )
            print(f"seed {seed}: alliance / auction mean wait: {ratio:.2f}x", flush=True)
    verdict = "met" if max(ratios) <= 1.25 and starved == 0 else "NOT met"
    print(
        f"\n{len(ratios)} seed(s) in {time.perf_counter() - tic:.0f} s wall: mean wait ratio "
        f"median {statistics.median(ratios):.2f}x, worst {max(ratios):.2f}x, "
        f"{starved} starved; target (<= 1.25x, none starved) {verdict}"
    )


if __name__ == "__main__":
    main()
