"""``cams plan``: one robot's PP pipeline on the mission's terrain, with its files written out.

A* on the robot's prior map → trajectory → tracking on the simulated body with
the robot file's errors and noise (seeded by the mission seed). Files in the
output folder:

``path.csv``        row,col,x,y of the planner's cells
``trajectory.csv``  the trajectory table (cams.motion.trajectory.COLUMNS)
``samples.csv``     t,x,y,theta,v,omega: the reference at 100 Hz
``tracking.csv``    t,x,y,theta,v,omega,wheel_left,wheel_right,x_e,y_e,theta_e at the
                    control rate: true pose, commanded (v, ω) and wheel rates, and the
                    error posture (5) of the true pose

The run lasts until PP's goal checker decides (:mod:`cams.motion.arrival`): the
trajectory files then include any corrective trajectories it drove.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from cams.config.mission import Mission
from cams.motion.navigation import Arrival, Navigator
from cams.world.sim import Body
from cams.world.site import gradient, site_maps
from cams.world.terrain import terrain_from_mission

SAMPLE_RATE = 100.0  # Hz, samples.csv


@dataclass(frozen=True)
class PlanRun:
    """What ``cams plan`` reports."""

    length: float  # m, of the trajectory
    duration: float  # s, of the trajectory
    energy: float  # J, drawn by the simulated body
    final_error: tuple[float, float]  # m, rad: distance and heading error at the end
    rms_lateral: float  # m, RMS of y_e over the run
    arrival: Arrival  # the goal checker's outcome: arrived or missed, with the residual
    files: tuple[Path, ...]


def _write(path: Path, header: str, rows: list[list]) -> Path:
    """A CSV; floats in shortest round-trip form."""
    lines = [header] + [",".join(map(repr, row)) for row in rows]
    path.write_text("\n".join(lines) + "\n")
    return path


def run_plan(
    mission: Mission,
    robot_id: str,
    goal: tuple[float, ...],
    out_dir: Path,
    *,
    start: tuple[float, float, float] | None = None,
    initial_error: tuple[float, float, float] = (0.0, 0.0, 0.0),
) -> PlanRun:
    """Plan, build and track one trajectory; write the four files into ``out_dir``.

    ``start`` defaults to the robot's start pose; the body starts at start +
    ``initial_error`` (world frame). Raises :class:`cams.planning.NoPath` if the goal
    cannot be reached, ValueError for a point off the terrain, KeyError for an
    unknown robot.
    """
    spec = mission.robot(robot_id)
    model = mission.model_of(robot_id)
    terrain = terrain_from_mission(mission)
    prior = site_maps(mission, model, include_hidden=False, terrain=terrain)
    pose = tuple(start) if start is not None else tuple(spec.start)
    nav = Navigator(model, prior, mission.file.planner)
    first = nav.go_to(pose, goal, 0.0)
    path = nav.path

    body = Body(
        model,
        tuple(p + e for p, e in zip(pose, initial_error, strict=True)),
        seed=mission.file.mission.seed,
    )
    dz_dx, dz_dy = gradient(terrain)
    dt = 1.0 / model.tracking.control_rate
    rows = []
    k = 0
    while nav.arrival is None:  # decided within SETTLE of each of a bounded number of rests
        t = k * dt
        wl, wr = nav.step(t, body.measured_pose(), dt)
        x, y, th = body.pose
        cell = terrain.world_to_cell(x, y, clip=True)
        along = dz_dx[cell] * math.cos(th) + dz_dy[cell] * math.sin(th)
        body.step(wl, wr, dt, roughness=float(prior.roughness[cell]), slope=float(along))
        rows.append(
            (
                t + dt,
                *body.pose,
                nav.controller.v,
                nav.controller.omega,
                wl,
                wr,
                *nav.error(t + dt, body.pose),
            )
        )
        k += 1
    log = np.array(rows).reshape(-1, 11)
    traj = nav.trajectory  # with the corrective trajectories, if any

    out_dir.mkdir(parents=True, exist_ok=True)
    cells = path.cells
    xs, ys = terrain.cell_to_world(cells[:, 0], cells[:, 1])
    files = [
        _write(
            out_dir / "path.csv",
            "row,col,x,y",
            [
                [*rc, x, y]
                for rc, x, y in zip(cells.tolist(), xs.tolist(), ys.tolist(), strict=True)
            ],
        ),
        out_dir / "trajectory.csv",
    ]
    files[1].write_text(traj.to_csv())
    ts = np.arange(0.0, traj.t_end + 0.5 / SAMPLE_RATE, 1.0 / SAMPLE_RATE)
    files.append(
        _write(
            out_dir / "samples.csv",
            "t,x,y,theta,v,omega",
            np.column_stack([ts, traj.samples(ts)]).tolist(),
        )
    )
    files.append(
        _write(
            out_dir / "tracking.csv",
            "t,x,y,theta,v,omega,wheel_left,wheel_right,x_e,y_e,theta_e",
            log.tolist(),
        )
    )
    xe, ye, te = log[-1, 8:] if len(log) else (0.0, 0.0, 0.0)
    return PlanRun(
        length=first.length,
        duration=first.duration,
        energy=body.energy,
        final_error=(math.hypot(xe, ye), abs(te)),
        rms_lateral=float(np.sqrt(np.mean(log[:, 9] ** 2))) if len(log) else 0.0,
        arrival=nav.arrival,
        files=tuple(files),
    )
