"""Task allocation: L-ALLIANCE against fixed-phi ALLIANCE and a centralized auction baseline.

    python benchmarks/allocation.py            # 24 seeded random missions
    python benchmarks/allocation.py --quick    # 20

Each mission is random but seeded: a mixed team of 4-16 robots (atrv-mini
scouts that survey, dig and drive; haulers that haul and drive) on a flat
site, and tasks with random dependencies (surveys, digs each with its haul,
drives). Every (robot, task) duration is the stock behaviour's own
``estimate`` from the robot's start pose (``cams.team.offline``: A* on the
prior map and the trajectory's time at the model's speeds, plus work and
trips). Then, with those durations:

- **adaptive**: the in-process team (:class:`cams.team.teamsim.TeamSim`) with
  L-ALLIANCE (``adaptive = true``, the default) and the ALLIANCE defaults;
- **fixed**: the same team with ``adaptive = false``: Parker's constants,
  ``phi = 60 s`` whatever the task;
- **auction**: the peer, a centralized dispatcher that knows everything:
  greedy sequential single-item auctions (each round, over every task whose
  dependencies are assigned, the robot-task pair that finishes earliest wins;
  a haul cannot finish before its dig), as Open-RMF's dispatcher does.

It prints each mission's makespans, then the median and worst ratios of
adaptive and fixed to the auction, and the timeouts (a run that has not
finished by 4x the auction's makespan + 600 s). Progress carries over on a
takeover in the abstract team, so fixed phi loses time here through the
overlap of claimants and yields, not through restarts (the end-to-end test
``tests/test_adaptive_run.py`` shows the restart livelock).
"""

from __future__ import annotations

import argparse
import random
import statistics
import tempfile
import time
from dataclasses import replace
from pathlib import Path

from cams.config.mission import Mission, load_mission
from cams.team.offline import start_estimates
from cams.team.teamsim import SimTask, TeamSim

SIZE = 40  # cells of 2 m: an 78 m square site
TICK = 1.0


def mission_text(seed: int) -> str:
    """A random mission: 4-16 robots, 3-10 tasks with dependencies."""
    rng = random.Random(seed)
    n = rng.randint(4, 16)
    haulers = max(1, round(n * rng.uniform(0.2, 0.4)))
    lines = [
        f'[mission]\nid = "alloc{seed}"\nseed = {seed}\ntime_limit = 20000.0\n',
        f'[terrain]\ngenerator = "flat"\nsize = [{SIZE}, {SIZE}]\nresolution = 2.0\n',
    ]

    def point() -> str:
        return f"[{rng.uniform(4, 2 * SIZE - 6):.1f}, {rng.uniform(4, 2 * SIZE - 6):.1f}]"

    for i in range(n):
        hauler = i < haulers
        sets = '["haul", "path_planner"]' if hauler else '["survey", "excavate", "path_planner"]'
        lines.append(
            f'[[robots]]\nid = "{"h" if hauler else "s"}{i}"\n'
            f'model = "{"hauler" if hauler else "atrv-mini"}"\n'
            f"start = {point()[:-1]}, {rng.uniform(-3, 3):.2f}]\nbehaviors = {sets}\n"
        )
    ids: list[str] = []
    for k in range(rng.randint(max(3, n // 3), max(4, n // 2 + 2))):
        deps = [d for d in ids if rng.random() < 0.2][:2]
        after = f"depends_on = {deps!r}\n".replace("'", '"')
        kind = rng.choice(["survey", "dig", "dig", "drive"])
        head = f'[[tasks]]\nid = "t{k}"\n{after}'
        if kind == "survey":
            points = ", ".join(point() for _ in range(rng.randint(2, 5)))
            lines.append(f'{head}behavior = "survey"\npoints = [{points}]\n')
        elif kind == "drive":
            lines.append(f'{head}behavior = "path_planner"\ngoal = {point()[:-1]}, 0.0]\n')
        else:
            site, dump = point(), point()
            work = rng.choice([30, 60, 120, 240])
            lines.append(f'{head}behavior = "excavate"\nsite = {site}\nwork = {work}\n')
            lines.append(
                f'[[tasks]]\nid = "t{k}h"\nbehavior = "haul"\nsite = {site}\ndump = {dump}\n'
                f'source = "t{k}"\nwork = {rng.choice([10, 20, 30])}\n'
            )
            ids.append(f"t{k}h")
        ids.append(f"t{k}")
    return "\n".join(lines)


def auction(mission: Mission, durations: dict[tuple[str, str], float]) -> float:
    """Makespan of greedy sequential single-item auctions over the same durations."""
    free = {r.id: 0.0 for r in mission.robots}
    finish: dict[str, float] = {}
    tasks = {t.id: t for t in mission.tasks}
    while len(finish) < len(tasks):
        best: tuple[float, str, str] | None = None
        for t in tasks.values():
            if t.id in finish or any(d not in finish for d in t.depends_on):
                continue
            if t.source is not None and t.source not in finish:
                continue  # its dig is auctioned first; the haul may overlap it
            ready = max((finish[d] for d in t.depends_on), default=0.0)
            for r in mission.robots:
                d = durations.get((r.id, t.id))
                if d is None:
                    continue
                done = max(free[r.id], ready) + d
                if t.source is not None:
                    done = max(done, finish[t.source])
                if best is None or done < best[0]:
                    best = (done, t.id, r.id)
        assert best is not None, "a task no robot can do"
        done, task, robot = best
        finish[task], free[robot] = done, done
    return max(finish.values())


def alliance(mission: Mission, durations, adaptive: bool, limit: float) -> float | None:
    """Makespan of the in-process team, or None if it had not finished by ``limit``."""
    sets = {}
    for r in mission.robots:
        per = mission.alliance[r.id]
        sets[r.id] = {
            t.id: replace(per[t.behavior], adaptive=adaptive)
            for t in mission.tasks
            if t.behavior in r.behaviors
        }
    tasks = [
        SimTask(t.id, max(durations.values()), tuple(t.depends_on), t.source) for t in mission.tasks
    ]
    sim = TeamSim(sets, tasks, tick=TICK, durations=durations, estimates=True)
    return sim.run(limit, stop_when_done=True).done_at


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="20 missions instead of 24")
    args = parser.parse_args()
    seeds = range(20 if args.quick else 24)
    rows, tic = [], time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        for seed in seeds:
            path = Path(tmp) / f"alloc{seed}.toml"
            path.write_text(mission_text(seed))
            mission = load_mission(path)
            durations = start_estimates(mission)
            base = auction(mission, durations)
            limit = 4 * base + 600.0
            adaptive = alliance(mission, durations, True, limit)
            fixed = alliance(mission, durations, False, limit)
            rows.append((seed, len(mission.robots), len(mission.tasks), base, adaptive, fixed))
            show = [f"{v:8.1f}" if v is not None else " timeout" for v in (base, adaptive, fixed)]
            print(
                f"seed {seed:2d}: {len(mission.robots):2d} robots {len(mission.tasks):2d} tasks  "
                f"auction {show[0]} s  adaptive {show[1]} s  fixed-phi {show[2]} s",
                flush=True,
            )
    print(f"\n{len(rows)} missions in {time.perf_counter() - tic:.0f} s wall")
    for name, col in (("adaptive", 4), ("fixed-phi", 5)):
        ratios = [r[col] / r[3] for r in rows if r[col] is not None]
        timeouts = sum(r[col] is None for r in rows)
        worst = max(rows, key=lambda r: (r[col] or float("inf")) / r[3])
        print(
            f"{name:>9} / auction makespan: median {statistics.median(ratios):.2f}x, "
            f"worst {max(ratios):.2f}x (seed {worst[0]}), timeouts {timeouts}"
        )


if __name__ == "__main__":
    main()
