"""Replanning in the loop: the Navigator's D* Lite replan against a fresh A* on the same change.

    python benchmarks/replanning.py            # 512² grids (256 m square at 0.5 m)
    python benchmarks/replanning.py --quick    # 256²

A robot drives along its first plan; a hidden boulder appears on the path ahead
and ``Navigator.update_map`` replans with D* Lite (on the move, from the end of
its lead chord, or after a stop from the rest cell). The peer is what the
Navigator did before issue 7: rebuild the edge costs of the updated map and run
a fresh A* (``plan_on_site``) from the same cell; A* alone (costs already built)
is shown too. Flat ground is the case with many tied keys; Mars-like ground the
ordinary one. Every ratio is measured in this run, and the replanned cost is
checked against the fresh A*.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
from scipy import ndimage

from cams.config.mission import MarsParams, PlannerSpec, Zone
from cams.config.robot_model import load_robot_model
from cams.motion.navigation import Navigator
from cams.planning import astar, plan_on_site, site_edge_costs
from cams.world.site import make_site_maps, zone_mask
from cams.world.terrain import generate_flat, generate_mars

REPO = Path(__file__).resolve().parents[1]
RES = 0.5


def best_of(fn, repeat: int) -> tuple[float, object]:
    """Smallest wall time of ``repeat`` calls, and the last result."""
    best, out = np.inf, None
    for _ in range(repeat):
        tic = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - tic)
    return best, out


def corners(site) -> tuple[tuple[float, float, float], tuple[float, float]]:
    """A start and a goal near opposite corners, in the largest free region of the site."""
    labels, _ = ndimage.label(~site.forbidden)
    biggest = np.argmax(np.bincount(labels.ravel())[1:]) + 1
    cells = np.argwhere(labels == biggest)
    s = cells[np.argmin(cells.sum(axis=1))]
    g = cells[np.argmax(cells.sum(axis=1) - 10 * (cells.min(axis=1) < 10))]
    (sx, gx), (sy, gy) = site.terrain.cell_to_world(np.array([s[0], g[0]]), np.array([s[1], g[1]]))
    return (float(sx), float(sy), 0.0), (float(gx), float(gy))


def case(name: str, terrain, repeat: int) -> list[tuple[str, str]]:
    """One map change on ``terrain``: D* Lite replan vs fresh A*, same cell, same map."""
    model = load_robot_model(REPO / "robots" / "atrv-mini.toml")
    weights = PlannerSpec(alpha1=0.01)
    prior = make_site_maps(terrain, model, weights, include_hidden=False)
    start, goal = corners(prior)
    ratios, fresh_only, equal = [], [], True
    for _ in range(repeat):
        nav = Navigator(model, prior, weights)
        traj = nav.go_to(start, goal, 0.0)
        t = 0.3 * traj.duration
        ref = traj.samples(np.arange(t, traj.t_end, 0.05))
        ahead = ref[np.argmax(np.hypot(ref[:, 0] - ref[0, 0], ref[:, 1] - ref[0, 1]) > 6.0)]
        rock = Zone(
            id="rock", kind="boulder", shape="circle", center=(ahead[0], ahead[1]), radius=2.0
        )
        hidden = zone_mask(terrain, [rock], weights.epsilon)
        site = replace(prior, forbidden=prior.forbidden | hidden)
        result = nav.update_map(site, t)
        assert result.cost_after is not None, result
        rest_xy = terrain.cell_to_world(*result.start_cell)
        t_fresh, fresh = best_of(
            lambda site=site, xy=rest_xy: plan_on_site(site, model, weights, xy, goal), 1
        )
        cost = site_edge_costs(site, model, weights)
        t_astar, _ = best_of(lambda cost=cost, r=result: astar(cost, r.start_cell, r.goal_cell), 1)
        equal &= abs(result.cost_after - fresh.cost) <= 1e-9 * fresh.cost
        ratios.append(result.seconds / t_fresh)
        fresh_only.append(result.seconds / t_astar)
        seconds, expanded = result.seconds, result.expanded
    n = terrain.shape[0]
    print(
        f"{name} {n}²: D* Lite replan {seconds * 1e3:.2f} ms ({expanded} expanded) vs "
        f"fresh plan_on_site {t_fresh * 1e3:.1f} ms, A* alone {t_astar * 1e3:.1f} ms "
        f"({fresh.expanded} expanded); cost {result.cost_after:.6f} vs {fresh.cost:.6f}"
    )
    return [
        (f"D* Lite replan / fresh cost build + A*, {name} {n}²", f"{min(ratios):.4f}"),
        (f"D* Lite replan / fresh A* alone, {name} {n}²", f"{min(fresh_only):.4f}"),
        (f"replanned cost = fresh A* cost, {name} {n}² (rel 1e-9)", "yes" if equal else "NO"),
    ]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="256² instead of 512²")
    parser.add_argument("--repeat", type=int, default=3, help="best of N runs (3)")
    args = parser.parse_args()
    n = 256 if args.quick else 512
    rows = case("flat", generate_flat((n, n), RES), args.repeat)
    mars = MarsParams(relief=1.0, craters=4, boulders=20)
    rows += case("mars", generate_mars((n, n), RES, mars, seed=3), args.repeat)
    print("\n| figure | measured |\n| --- | --- |")
    for name, value in rows:
        print(f"| {name} | {value} |")


if __name__ == "__main__":
    main()
