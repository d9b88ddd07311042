"""Tracking and trajectory benchmarks; every figure is measured in this run.

    python benchmarks/tracking.py           # all figures, a Markdown table at the end
    python benchmarks/tracking.py --quick   # fewer paths, a smaller terrain for the 1 km path

Targets (issue 4):
- RMS lateral (cross-track) error of the DESIGN §5 law <= 0.5 x a regulated
  pure-pursuit tracker (the kind Nav2 ships, written below), on the same planned
  trajectories, bodies, errors, noise and seeds;
- one control step (error posture, law, saturation, wheel speeds) <= 50 µs;
- a 1 km planned path becomes a trajectory in <= 50 ms.
"""

from __future__ import annotations

import argparse
import math
import time
import timeit

import numpy as np

from cams.config.mission import MarsParams, PlannerSpec, Zone
from cams.config.robot_model import RobotModel, load_robot_model
from cams.motion.control import TrackingController, saturate
from cams.motion.geometry import grid_lookup
from cams.motion.segments import _clothoid_end
from cams.motion.trajectory import Trajectory, trajectory_from_path
from cams.planning import plan_on_site
from cams.world.kinematics import wheel_speeds
from cams.world.sim import Body
from cams.world.site import make_site_maps
from cams.world.terrain import generate_mars


class RegulatedPurePursuit:
    """Baseline: Nav2's RegulatedPurePursuitController, reduced to its geometric core.

    Lookahead L = clamp(v · lookahead_time, min, max) along the path from the
    closest point; curvature κ = 2 y_L / L² of the lookahead point in the robot
    frame; speed = the path's desired speed (here the reference profile at the
    closest point, so it honours slow zones too), regulated down on tight curves
    (radius below ``regulated_min_radius``) and when approaching the goal; then
    ω = v κ, through the same saturation of (3).
    """

    def __init__(
        self,
        model: RobotModel,
        traj: Trajectory,
        *,
        lookahead_time: float = 1.5,
        min_lookahead: float = 0.3,
        max_lookahead: float = 0.9,
        regulated_min_radius: float = 0.9,
        approach_dist: float = 0.6,
        min_approach_v: float = 0.05,
    ):
        self.model, self.limits = model, model.limits
        t = np.arange(traj.t_start, traj.t_end + 0.02, 0.02)
        ref = traj.samples(t)
        keep = np.concatenate([[True], np.hypot(*np.diff(ref[:, :2], axis=0).T) > 1e-4])
        self.path, self.speed = ref[keep, :2], np.maximum(ref[keep, 3], 0.0)
        seg = np.hypot(*np.diff(self.path, axis=0).T)
        self.s = np.concatenate([[0.0], np.cumsum(seg)])
        self.la = (lookahead_time, min_lookahead, max_lookahead)
        self.r_min = regulated_min_radius
        self.approach, self.v_approach = approach_dist, min_approach_v
        self.v = self.omega = 0.0
        self.i = 0  # closest index, searched forward only (as Nav2 prunes the path)

    def command(self, pose, dt):
        x, y, th = pose
        window = self.path[self.i : self.i + 200]
        self.i += int(np.argmin(np.hypot(window[:, 0] - x, window[:, 1] - y)))
        desired = max(self.speed[self.i : self.i + 25].max(), self.v_approach)
        t_la, lo, hi = self.la
        lookahead = min(max(abs(self.v) * t_la, lo), hi)
        j = min(int(np.searchsorted(self.s, self.s[self.i] + lookahead)), len(self.path) - 1)
        dx, dy = self.path[j, 0] - x, self.path[j, 1] - y
        xl = math.cos(th) * dx + math.sin(th) * dy
        yl = -math.sin(th) * dx + math.cos(th) * dy
        dist2 = xl * xl + yl * yl
        kappa = 2.0 * yl / dist2 if dist2 > 1e-12 else 0.0
        v = desired
        if abs(kappa) > 1e-9 and 1.0 / abs(kappa) < self.r_min:  # curvature regulation
            v *= (1.0 / abs(kappa)) / self.r_min
        remaining = self.s[-1] - self.s[self.i]
        if remaining < self.approach:  # approach regulation
            v = max(v * remaining / self.approach, self.v_approach) if remaining > 0.02 else 0.0
        if xl < 0.0 and dist2 > 0.04:  # lookahead behind: rotate to it (Nav2 rotate-to-heading)
            v, omega = 0.0, math.copysign(self.limits.omega_max, yl)
        else:
            omega = v * kappa
        self.v, self.omega = saturate(v, omega, self.v, self.omega, dt, self.limits)
        return self.v, self.omega


def cross_track(path: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """Distance from each point to the polyline ``path`` (dense, so nearest vertex suffices)."""
    out = np.empty(len(xy))
    for k in range(0, len(xy), 512):
        chunk = xy[k : k + 512, None, :] - path[None, :, :]
        d = np.hypot(chunk[..., 0], chunk[..., 1])
        out[k : k + 512] = d.min(axis=1)
    return out


def run(model, traj, site, tracker: str, seed: int, radius_error) -> np.ndarray:
    """Closed loop until the reference has rested 3 s; returns the true positions."""
    body = Body(model, traj.sample(traj.t_start)[:3], seed=seed, wheel_radius_error=radius_error)
    dt = 1.0 / model.tracking.control_rate
    law, rpp = TrackingController(model), RegulatedPurePursuit(model, traj)
    xy = []
    for k in range(int((traj.duration + 3.0) / dt)):
        t = traj.t_start + k * dt
        pose = body.measured_pose()
        v, w = law.command(traj.sample(t), pose, dt) if tracker == "law" else rpp.command(pose, dt)
        x, y, _ = body.pose
        body.step(*wheel_speeds(v, w, model), dt, roughness=float(site.at(site.roughness, x, y)))
        xy.append(body.pose[:2])
    return np.array(xy)


def site(size: int, resolution: float, seed: int, model: RobotModel):
    terrain = generate_mars(
        (size, size),
        resolution,
        MarsParams(relief=1.0, craters=size // 40, crater_radius=(2.0, 6.0), boulders=size // 4),
        seed,
    )
    extent = (size - 1) * resolution
    zones = [
        Zone(id=f"z{i}", shape="circle", center=tuple(c), radius=extent / 20)
        for i, c in enumerate(np.random.default_rng(seed).uniform(0.3, 0.7, (3, 2)) * extent)
    ]
    planner = PlannerSpec(alpha1=0.01, delta=1.0)
    return make_site_maps(terrain, model, planner, zones, include_hidden=False), planner


def free_point(site_maps, rng, margin):
    x0, y0, x1, y1 = site_maps.terrain.extent
    while True:
        x, y = rng.uniform(x0 + margin, x1 - margin), rng.uniform(y0 + margin, y1 - margin)
        if not site_maps.at(site_maps.forbidden, x, y):
            return x, y


def trajectory_on(site_maps, model, planner, start, goal):
    path = plan_on_site(site_maps, model, planner, start, goal)
    xs, ys = site_maps.terrain.cell_to_world(path.cells[:, 0], path.cells[:, 1])
    t = site_maps.terrain
    return np.column_stack([xs, ys]), dict(
        slow_zone_fn=grid_lookup(site_maps.slow_zone, t.resolution, t.origin),
        rough_fn=grid_lookup(site_maps.rough_patch, t.resolution, t.origin),
        forbidden_fn=grid_lookup(site_maps.forbidden, t.resolution, t.origin, outside=True),
        tolerance=0.5 * t.resolution,
    )


DISTURBANCES = {
    "robot file [body]": [None],  # the model's own radius/track errors, noise and slip
    "±5 % unequal wheels": [(0.05, -0.05), (-0.05, 0.05)],  # plus the file's noise and slip
}


def tracking_ratio(quick: bool) -> list[tuple[str, str, str]]:
    rows = []
    for name in ("atrv-mini", "hauler"):
        model = load_robot_model(f"robots/{name}.toml")
        sm, planner = site(96, 0.5, seed=5, model=model)
        rng = np.random.default_rng(1)
        trajectories = []
        for _ in range(2 if quick else 4):
            start, goal = free_point(sm, rng, 3.0), free_point(sm, rng, 3.0)
            pts, options = trajectory_on(sm, model, planner, start, goal)
            ahead = pts[min(3, len(pts) - 1)] - pts[0]
            trajectories.append(
                trajectory_from_path(
                    pts, model, start_theta=math.atan2(ahead[1], ahead[0]), **options
                )
            )
        for label, radius_errors in DISTURBANCES.items():
            law_sq = rpp_sq = 0.0
            n = 0
            for trial, traj in enumerate(trajectories):
                ref = traj.samples(np.arange(traj.t_start, traj.t_end, 0.01))[:, :2]
                for j, radius_error in enumerate(radius_errors):
                    seed = 10 * trial + j
                    e_law = cross_track(ref, run(model, traj, sm, "law", seed, radius_error))
                    e_rpp = cross_track(ref, run(model, traj, sm, "rpp", seed, radius_error))
                    law_sq += float(np.sum(e_law**2))
                    rpp_sq += float(np.sum(e_rpp**2))
                    n += len(e_law)
            law_rms, rpp_rms = math.sqrt(law_sq / n), math.sqrt(rpp_sq / n)
            ratio = law_rms / rpp_rms
            print(
                f"{name}, {label}: RMS cross-track error, law (7) {law_rms * 100:.2f} cm, "
                f"regulated pure pursuit {rpp_rms * 100:.2f} cm: ratio {ratio:.3f} "
                f"(target <= 0.5)"
            )
            rows.append(
                (
                    f"RMS lateral error vs regulated pure pursuit, {name}, {label}",
                    f"{law_rms * 100:.2f} cm vs {rpp_rms * 100:.2f} cm",
                    f"{ratio:.3f} (≤ 0.5) {'met' if ratio <= 0.5 else 'MISSED'}",
                )
            )
    return rows


def control_step() -> list[tuple[str, str, str]]:
    model = load_robot_model("robots/atrv-mini.toml")
    ctl = TrackingController(model)
    ref, pose = (1.0, 2.0, 0.3, 0.8, 0.2), (0.97, 2.02, 0.31)

    def step():
        v, w = ctl.command(ref, pose, 0.02)
        return wheel_speeds(v, w, model)

    n = 20000
    best = min(timeit.repeat(step, number=n, repeat=5)) / n
    print(
        f"one control step (error posture, law, saturation, wheel speeds): {best * 1e6:.2f} µs "
        f"= {best / 50e-6:.3f} x the 50 µs target"
    )
    return [
        (
            "one control step (posture, law, saturation, wheels)",
            f"{best * 1e6:.2f} µs",
            f"{best / 50e-6:.3f} × 50 µs {'met' if best <= 50e-6 else 'MISSED'}",
        )
    ]


def kilometre(quick: bool) -> list[tuple[str, str, str]]:
    model = load_robot_model("robots/atrv-mini.toml")
    size = 512 if quick else 800
    sm, planner = site(size, 1.0, seed=9, model=model)
    x0, y0, x1, y1 = sm.terrain.extent
    legs = [free_point(sm, np.random.default_rng(s), 5.0) for s in (1, 2, 3, 4)]
    pts, options = [], {}
    for a, b in zip(legs, legs[1:], strict=False):
        leg, options = trajectory_on(sm, model, planner, a, b)
        pts.append(leg if not pts else leg[1:])
    pts = np.vstack(pts)
    along = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(pts, axis=0).T))])
    pts = pts[: int(np.searchsorted(along, 1000.0)) + 1]  # the first kilometre
    length = float(along[len(pts) - 1])
    best = cpu = np.inf
    for _ in range(5):
        _clothoid_end.cache_clear()  # no quadrature reused from the previous run
        t, c = time.perf_counter(), time.process_time()
        traj = trajectory_from_path(pts, model, start_theta=0.0, **options)
        best = min(best, time.perf_counter() - t)
        cpu = min(cpu, time.process_time() - c)
    print(
        f"{length:.0f} m planned path ({len(pts)} cells) -> trajectory ({len(traj.table) - 1} "
        f"segments, {traj.length:.0f} m, {traj.duration:.0f} s): {best * 1e3:.1f} ms wall "
        f"({cpu * 1e3:.1f} ms CPU) = {best / 0.05:.3f} x the 50 ms target"
    )
    return [
        (
            f"{length:.0f} m path → trajectory",
            f"{best * 1e3:.1f} ms ({cpu * 1e3:.1f} ms CPU)",
            f"{best / 0.05:.3f} × 50 ms {'met' if best <= 0.05 else 'MISSED'}",
        )
    ]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true")
    args = parser.parse_args()
    rows = control_step() + kilometre(args.quick) + tracking_ratio(args.quick)
    print("\n| benchmark | measured | ratio (target) |\n| --- | --- | --- |")
    for row in rows:
        print("| " + " | ".join(row) + " |")


if __name__ == "__main__":
    main()
