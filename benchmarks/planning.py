"""Planner and terrain-cost benchmarks; every figure is a ratio measured in this run.

    python benchmarks/planning.py            # all figures, a Markdown table at the end
    python benchmarks/planning.py --quick    # 512² / 1024² instead of 1024² / 2048²

Targets (issue 3, issue 19): fresh A* <= 0.25 x scikit-image MCP_Geometric at
equal cost on every kind of field (:data:`FIELDS`: fractal, uniform noise,
smoothed noise, and costs from a real-looking terrain);
D* Lite replan after a 20 x 20 block near the start <= 0.05 x a fresh A*; peak
memory of a 2048² plan <= 1.5 GB; whole 2048² terrain cost <= 5 s.

Times are CPU seconds of this process (time.process_time), best of --repeat,
so that other jobs sharing the machine disturb the ratios less; --wall uses
wall-clock time instead. Everything here runs on one thread.
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
from scipy import ndimage
from skimage.graph import MCP_Geometric

from cams.config.mission import MarsParams, PlannerSpec, Zone
from cams.config.robot_model import load_robot_model
from cams.planning import DStarLite, astar, edge_costs_from_nodes, edge_costs_from_terrain, forbid
from cams.world.site import make_site_maps
from cams.world.terrain import fractal_relief, generate_mars

REPO = Path(__file__).resolve().parents[1]


TIMER = {"now": time.process_time}  # CPU seconds by default; --wall switches to wall time


def clock(fn, repeat: int = 1):
    """Best time of ``repeat`` calls, and the last result."""
    best, out = np.inf, None
    now = TIMER["now"]
    for _ in range(repeat):
        t = now()
        out = fn()
        best = min(best, now() - t)
    return best, out


def smooth_costs(n: int, seed: int) -> np.ndarray:
    """Random smooth node costs in [1, 10]."""
    return 1.0 + 9.0 * fractal_relief((n, n), 0.8, seed)


def uniform_noise(n: int, seed: int) -> np.ndarray:
    """Independent node costs, uniform in [1, 11]."""
    return 1.0 + 10.0 * np.random.default_rng(seed).random((n, n))


def smoothed_noise(n: int, seed: int, sigma: float = 2.0) -> np.ndarray:
    """Uniform noise in [1, 11], Gaussian-filtered (sigma cells): a narrow band around 6."""
    return ndimage.gaussian_filter(uniform_noise(n, seed), sigma)


def terrain_costs(n: int, seed: int) -> np.ndarray:
    """Node costs 1 + 10 x normalised slope of a Mars-like terrain (craters, boulders)."""
    terrain = generate_mars((n, n), 0.5, MarsParams(relief=8.0, craters=40, boulders=2000), seed)
    gy, gx = np.gradient(terrain.elevation, 0.5)
    slope = np.hypot(gx, gy)
    return 1.0 + 10.0 * slope / slope.max()


FIELDS = {
    "fractal": smooth_costs,
    "uniform noise": uniform_noise,
    "smoothed noise": smoothed_noise,
    "terrain": terrain_costs,
}


def fresh_plan(kind: str, n: int, repeat: int) -> list[tuple[str, str, str]]:
    """Fresh A* against MCP_Geometric corner to corner on one field of ``kind``."""
    node = FIELDS[kind](n, n)
    goal = (n - 1, n - 1)

    def mcp():
        costs, _ = MCP_Geometric(node, fully_connected=True).find_costs([(0, 0)], [goal])
        return float(costs[goal])

    t_mcp, c_mcp = clock(mcp, repeat)
    t_build, edges = clock(lambda: edge_costs_from_nodes(node), repeat)
    t_astar, path = clock(lambda: astar(edges, (0, 0), goal), repeat)
    same = abs(path.cost - c_mcp) <= 1e-9 * c_mcp
    print(
        f"{kind} {n}² (costs {node.min():.2f}-{node.max():.2f}): MCP_Geometric {t_mcp:.3f} s, "
        f"edge costs {t_build:.3f} s, astar {t_astar:.3f} s "
        f"({path.expanded / n / n:.0%} of cells expanded), cost {path.cost:.6f} vs "
        f"{c_mcp:.6f} ({'equal' if same else 'DIFFERENT'})"
    )
    return [
        (f"fresh A* {kind} {n}² / MCP_Geometric", f"{t_astar / t_mcp:.2f}", "<= 0.25"),
        (f"edge costs + A* {kind} {n}² / MCP_Geometric", f"{(t_build + t_astar) / t_mcp:.2f}", "-"),
        (f"A* cost = MCP cost {kind} {n}² (rel 1e-9)", "yes" if same else "NO", "yes"),
    ]


def _replan_once(edges: np.ndarray, start, goal):
    """First plan, then a 20 x 20 block across the path 60 cells from the start."""
    planner = DStarLite(edges, start, goal)
    t_first, path = clock(planner.plan)
    r, c = path.cells[min(60, len(path.cells) - 1)]
    block = np.zeros(edges.shape[1:], bool)
    block[max(r - 10, 0) : r + 10, max(c - 10, 0) : c + 10] = True
    blocked = edges.copy()
    changed = forbid(blocked, block)
    t_replan, new = clock(lambda: (planner.update(blocked, changed), planner.plan())[1])
    t_fresh, fresh = clock(lambda: astar(blocked, start, goal))
    return t_first, t_replan, t_fresh, new, fresh


def replan(n: int, repeat: int) -> list[tuple[str, str, str]]:
    node = smooth_costs(n, seed=7)
    start, goal = (0, 0), (n - 1, n - 1)
    edges = edge_costs_from_nodes(node)
    times, ratios, equal = [], [], True
    for _ in range(repeat):
        t_first, t_replan, t_fresh, new, fresh = _replan_once(edges, start, goal)
        equal &= abs(new.cost - fresh.cost) <= 1e-9 * fresh.cost
        times.append((t_first, t_replan, t_fresh))
        ratios.append(t_replan / t_fresh)
    t_first, t_replan, t_fresh = times[int(np.argmin(ratios))]
    print(
        f"{n}² D* Lite: first plan {t_first:.3f} s, replan after a 20x20 block "
        f"{t_replan * 1e3:.2f} ms ({new.expanded} expanded) vs fresh A* {t_fresh:.3f} s "
        f"({fresh.expanded} expanded); cost {new.cost:.6f} vs {fresh.cost:.6f}"
    )
    return [
        (f"D* Lite replan / fresh A* {n}², 20x20 block", f"{min(ratios):.4f}", "<= 0.05"),
        ("D* Lite cost = fresh A* cost (rel 1e-9)", "yes" if equal else "NO", "yes"),
    ]


def peak_memory(n: int) -> list[tuple[str, str, str]]:
    """Peak resident memory of a fresh process that builds the costs and plans once."""
    code = (
        f"import resource, sys; sys.path.insert(0, {str(REPO)!r}); "
        "import benchmarks.planning as b; "
        "from cams.planning import astar, edge_costs_from_nodes; "
        f"e = edge_costs_from_nodes(b.smooth_costs({n}, 1)); "
        f"astar(e, (0, 0), ({n - 1}, {n - 1})); "
        "print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    gb = int(out.stdout.split()[-1]) / 1024**2
    print(f"{n}² plan: peak RSS {gb:.2f} GB (Python, numpy, numba and the (8, H, W) costs)")
    return [(f"peak memory of a {n}² plan", f"{gb:.2f} GB", "<= 1.5 GB")]


def terrain_cost(n: int, repeat: int) -> list[tuple[str, str, str]]:
    robot = load_robot_model(REPO / "robots" / "atrv-mini.toml")
    terrain = generate_mars(
        (n, n),
        0.5,
        MarsParams(relief=8.0, craters=40, crater_radius=(4.0, 30.0), boulders=2000),
        seed=1,
    )
    weights = PlannerSpec(alpha1=0.005, epsilon=2.0, tau=0.5, delta=4.0)
    zones = [
        Zone(id="mines", shape="circle", center=(300.0, 200.0), radius=25.0),
        Zone(
            id="sand",
            shape="polygon",
            points=[(100.0, 600.0), (180.0, 600.0), (200.0, 700.0), (120.0, 720.0)],
        ),
    ]

    def build():
        site = make_site_maps(terrain, robot, weights, zones, include_hidden=False)
        return edge_costs_from_terrain(
            terrain, robot, weights, roughness=site.roughness, forbidden=site.forbidden
        )

    t, edges = clock(build, repeat)
    print(
        f"{n}² terrain cost (roughness, slope, masks, edge costs): {t:.2f} s, "
        f"{np.isinf(edges).mean():.1%} of edges forbidden"
    )
    return [(f"whole terrain cost {n}²", f"{t:.2f} s", "<= 5 s")]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="smaller grids")
    parser.add_argument("--repeat", type=int, default=3, help="best of N timings (3)")
    parser.add_argument("--wall", action="store_true", help="wall-clock instead of CPU time")
    parser.add_argument("--json", type=Path, help="also write the rows here")
    args = parser.parse_args()
    if args.wall:
        TIMER["now"] = time.perf_counter
    small, large = (512, 1024) if args.quick else (1024, 2048)
    warm = edge_costs_from_nodes(smooth_costs(32, 0))  # compile (or load) the numba kernels
    astar(warm, (0, 0), (31, 31))
    planner = DStarLite(warm, (0, 0), (31, 31))
    planner.plan()
    planner.update(warm, np.array([[3, 3]]))
    planner.plan()
    rows = [
        row for n in (small, large) for kind in FIELDS for row in fresh_plan(kind, n, args.repeat)
    ]
    rows += replan(small, args.repeat)
    rows += peak_memory(large)
    rows += terrain_cost(large, args.repeat)
    print("\n| figure | measured | target |\n| --- | --- | --- |")
    for name, value, target in rows:
        print(f"| {name} | {value} | {target} |")
    print(
        f"\n(peak RSS of this process: "
        f"{resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024**2:.2f} GB)"
    )
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
