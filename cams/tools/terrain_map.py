"""The report's ``terrain.png``: the site, and where each robot planned, drove and stopped.

Hillshaded terrain, prohibited zones with their ε margin and δ slow zone,
hidden obstacles (found cells marked), each robot's planned trajectories
(dashed) and driven track (solid) from its start (dot), the stops a replan
inserted (×, from the ``stop_inserted`` events, at the point of rest) and the
replans on the move (◆, ``replanned`` events with ``on_the_move``), and
contacts between robots (a red × with the pair's ids).

A plan's own stop rows are not stops to mark: every leg of a survey, every
goal, ends in one. A team of up to :data:`~cams.tools.figures.FLEET` robots
gets a legend entry per robot; a fleet gets robot ids at their final poses
(one colour each) and a legend of the marks only, below the map, so nothing
covers the site.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")  # files only, never a window
import matplotlib.pyplot as plt  # noqa: E402 (after the backend choice)
import numpy as np  # noqa: E402
from matplotlib import patheffects  # noqa: E402
from matplotlib.collections import LineCollection  # noqa: E402
from matplotlib.colors import LightSource  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402

from cams.runtime.contact import contacts_of  # noqa: E402
from cams.tools.figures import DPI, _colours, _save, is_fleet  # noqa: E402
from cams.tools.run import Run, plan_trajectories  # noqa: E402
from cams.world.site import zone_mask  # noqa: E402
from cams.world.terrain import Terrain, terrain_from_mission  # noqa: E402

#: Inches (pixels = inches * DPI) of a small team's map, and a fleet's: room for the
#: ids and, under the map, the legend.
TERRAIN_SIZE = (8.0, 8.0)
FLEET_TERRAIN_SIZE = (12.0, 13.0)
SAMPLES = 200  # points drawn along one planned trajectory
#: Of a fleet's driven tracks, at most this many points a robot (states decimated).
TRACK_POINTS = 600


def terrain_size(robots: int) -> tuple[float, float]:
    """Inches (width, height) of ``terrain.png`` for a team of ``robots``."""
    return FLEET_TERRAIN_SIZE if is_fleet(robots) else TERRAIN_SIZE


def _point(value: Any) -> tuple[float, float] | None:
    """An event detail's [x, y] of finite numbers, else None (details are free-form)."""
    if isinstance(value, list | tuple) and len(value) == 2:
        if all(isinstance(v, int | float) and math.isfinite(v) for v in value):
            return float(value[0]), float(value[1])
    return None


def stop_points(run: Run, robot: str) -> list[tuple[float, float]]:
    """Where a replan made ``robot`` stop: each ``stop_inserted`` event's point of rest.

    The ``rest`` of the event (where the inserted stop segment comes to rest), or
    its ``at`` (where the segment begins) if it names no rest; each place once.
    """
    points: dict[tuple[float, float], None] = {}
    for e in run.events:
        if e.robot == robot and e.event == "stop_inserted":
            p = _point(e.detail.get("rest")) or _point(e.detail.get("at"))
            if p is not None:
                points[(round(p[0], 3), round(p[1], 3))] = None
    return list(points)


def moving_replans(run: Run, robot: str) -> list[tuple[float, float]]:
    """Where ``robot`` replanned on the move (no stop): its ``replanned`` events' ``at``."""
    out = []
    for e in run.events:
        if e.robot == robot and e.event == "replanned" and e.detail.get("on_the_move"):
            if (p := _point(e.detail.get("at"))) is not None:
                out.append(p)
    return out


def plot_terrain(run: Run, path: Path) -> Path:
    """Write ``terrain.png`` (module docstring) and return its path."""
    mission = run.mission
    terrain = terrain_from_mission(mission)
    fleet = is_fleet(len(mission.robots))
    fig, ax = plt.subplots(figsize=terrain_size(len(mission.robots)), dpi=DPI)
    _site(ax, run, terrain)
    if fleet:
        _fleet(ax, run)
    else:
        _team(ax, run)
    _contacts(ax, run)
    x0, y0, x1, y1 = terrain.extent
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(
        f"{mission.id}: red prohibited (solid: ε margin, dashed: δ slow zone), purple hidden"
        + (", black no data" if terrain.nodata is not None else ""),
        fontsize="small",
    )
    if fleet:  # under the map, inside the figure: the marks, not the robots
        fig.subplots_adjust(left=0.07, right=0.98, top=0.95, bottom=0.12)
        ax.legend(
            handles=_fleet_legend(run),
            loc="upper center",
            bbox_to_anchor=(0.5, -0.05),
            ncol=4,
            fontsize="small",
            frameon=False,
        )
    else:
        if ax.get_legend_handles_labels()[0]:
            ax.legend(loc="upper right", fontsize="x-small", framealpha=0.8)
        fig.tight_layout()
    return _save(fig, path)


def _site(ax: plt.Axes, run: Run, terrain: Terrain) -> None:
    """Hillshade, zones, hidden obstacles and the cells robots found blocked."""
    mission = run.mission
    p = mission.file.planner
    x0, y0, x1, y1 = terrain.extent
    extent = (x0, x1, y0, y1)  # matplotlib's order
    shade = LightSource(azdeg=315, altdeg=45).hillshade(
        terrain.elevation, vert_exag=3.0, dx=terrain.resolution, dy=terrain.resolution
    )
    ax.imshow(shade, cmap="gray", origin="lower", extent=extent, vmin=0, vmax=1)
    ax.imshow(terrain.elevation, cmap="terrain", origin="lower", extent=extent, alpha=0.35)
    xs = terrain.origin[0] + terrain.resolution * np.arange(terrain.shape[1])
    ys = terrain.origin[1] + terrain.resolution * np.arange(terrain.shape[0])
    zones = mission.file.prohibited
    if zones:
        core = zone_mask(terrain, zones)
        ax.contourf(xs, ys, core, levels=[0.5, 1.5], colors=["red"], alpha=0.45)
        ax.contour(
            xs,
            ys,
            zone_mask(terrain, zones, p.epsilon),
            levels=[0.5],
            colors=["red"],
            linewidths=1.2,
        )
        ax.contour(
            xs,
            ys,
            zone_mask(terrain, zones, p.epsilon + p.delta),
            levels=[0.5],
            colors=["orange"],
            linewidths=1.0,
            linestyles="dashed",
        )
    if mission.file.hidden_obstacles:
        ax.contour(
            xs,
            ys,
            zone_mask(terrain, mission.file.hidden_obstacles),
            levels=[0.5],
            colors=["purple"],
            linewidths=0.8,
            linestyles="dotted",
        )
    if terrain.nodata is not None:  # a DEM's no-data cells, forbidden like a prohibited zone
        ax.contourf(xs, ys, terrain.nodata, levels=[0.5, 1.5], colors=["black"], alpha=0.55)
    found = np.array([c for o in run.obstacles for c in o.cells], dtype=float).reshape(-1, 2)
    if len(found):
        fx, fy = terrain.cell_to_world(found[:, 0], found[:, 1])
        ax.scatter(fx, fy, marker="s", s=10, color="purple", label="hidden obstacle found")


def _planned(run: Run, robot: str) -> list[np.ndarray]:
    """(N, 2) points along each of the robot's planned trajectories."""
    return [
        tr.samples(np.linspace(tr.t_start, tr.t_end, SAMPLES))[:, :2]
        for tr in plan_trajectories(run.plans.get(robot, []))
    ]


def _track(run: Run, robot: str, most: int | None = None) -> np.ndarray:
    """(N, 2) driven positions of the robot, every state or ``most`` evenly kept."""
    states = run.states.get(robot, [])
    step = max(1, math.ceil(len(states) / most)) if most else 1
    kept = [*states[::step], *states[-1:]] if states else []
    return np.array([s.pose[:2] for s in kept], dtype=float).reshape(-1, 2)


def _team(ax: plt.Axes, run: Run) -> None:
    """A small team: the robots' artists, each with its legend entry."""
    colour = _colours(run)
    moved = False
    for r in run.mission.robots:
        c = colour[r.id]
        for k, q in enumerate(_planned(run, r.id)):
            ax.plot(
                q[:, 0],
                q[:, 1],
                color=c,
                lw=0.9,
                ls="--",
                label=f"{r.id} planned" if k == 0 else None,
            )
        track = _track(run, r.id)
        if len(track):
            ax.plot(track[:, 0], track[:, 1], color=c, lw=1.8, label=f"{r.id} driven")
        ax.plot(r.start[0], r.start[1], marker="o", color=c, ms=7, mec="black")
        if stops := stop_points(run, r.id):
            ax.scatter(
                *zip(*stops, strict=True),
                marker="X",
                s=70,
                color=c,
                edgecolors="black",
                zorder=5,
                label=f"{r.id} stop (replan)",
                gid=f"stops {r.id}",
            )
        if moves := moving_replans(run, r.id):
            ax.scatter(
                *zip(*moves, strict=True),
                marker="D",
                s=30,
                color=c,
                edgecolors="black",
                zorder=5,
                label=None if moved else "replan on the move",
                gid=f"replans on the move {r.id}",
            )
            moved = True


def _fleet(ax: plt.Axes, run: Run) -> None:
    """A fleet: every robot's lines as one collection each, its id at its final pose."""
    colour = _colours(run)
    robots = [r.id for r in run.mission.robots]
    planned = [(q, colour[r]) for r in robots for q in _planned(run, r)]
    tracks = [(_track(run, r, TRACK_POINTS), colour[r]) for r in robots]
    tracks = [(t, c) for t, c in tracks if len(t) > 1]
    if planned:
        ax.add_collection(
            LineCollection([q for q, _ in planned], colors=[c for _, c in planned], lw=0.7, ls="--")
        )
    if tracks:
        ax.add_collection(
            LineCollection([t for t, _ in tracks], colors=[c for _, c in tracks], lw=1.4)
        )
    starts = np.array([r.start[:2] for r in run.mission.robots], dtype=float)
    dots = {"edgecolors": "black", "linewidths": 0.5}
    ax.scatter(*starts.T, marker="o", s=18, c=[colour[r] for r in robots], zorder=4, **dots)
    for marker, size, where, gid in (
        ("X", 70, stop_points, "stops"),
        ("D", 28, moving_replans, "replans on the move"),
    ):
        pts = [(p, colour[r]) for r in robots for p in where(run, r)]
        if pts:
            xy = np.array([p for p, _ in pts])
            ax.scatter(
                *xy.T, marker=marker, s=size, c=[c for _, c in pts], zorder=5, gid=gid, **dots
            )
    halo = [patheffects.withStroke(linewidth=2.0, foreground="white")]
    for r in run.mission.robots:
        states = run.states.get(r.id, [])
        x, y = states[-1].pose[:2] if states else r.start[:2]
        ax.plot(x, y, marker="s", ms=4, color=colour[r.id], mec="black", mew=0.5, zorder=6)
        ax.annotate(
            r.id,
            (x, y),
            xytext=(3, 3),
            textcoords="offset points",
            fontsize=6,
            color=_ink(colour[r.id]),
            path_effects=halo,
            zorder=7,
        )


def _ink(colour: tuple[float, ...]) -> tuple[float, ...]:
    """The colour darkened to a luminance of at most 0.45, legible over a white halo."""
    luminance = 0.299 * colour[0] + 0.587 * colour[1] + 0.114 * colour[2]
    return tuple(v * min(1.0, 0.45 / luminance) for v in colour[:3]) if luminance else colour


def _fleet_legend(run: Run) -> list[Line2D]:
    """Legend handles of a fleet's map: what each kind of mark means, in grey."""
    grey = "dimgray"
    out = [
        Line2D([], [], color=grey, lw=0.7, ls="--", label="planned (robot's colour)"),
        Line2D([], [], color=grey, lw=1.4, label="driven"),
        Line2D([], [], color=grey, marker="o", mec="black", ls="none", label="start"),
        Line2D([], [], color=grey, marker="s", mec="black", ls="none", label="final pose, id"),
        Line2D([], [], color=grey, marker="X", mec="black", ls="none", label="stop (replan)"),
        Line2D([], [], color=grey, marker="D", mec="black", ls="none", label="replan on the move"),
    ]
    if run.obstacles:
        out.append(Line2D([], [], color="purple", marker="s", ls="none", label="obstacle found"))
    if contacts_of(run.events):
        out.append(Line2D([], [], color="red", marker="x", mew=3, ls="none", label="contact"))
    return out


def _contacts(ax: plt.Axes, run: Run) -> None:
    """A red × with the pair's ids at each contact between robots."""
    for k, c in enumerate(contacts_of(run.events)):
        ax.scatter(
            [c.at[0]],
            [c.at[1]],
            marker="x",
            s=140,
            linewidths=3,
            color="red",
            zorder=6,
            label="contact" if k == 0 else None,
        )
        ax.annotate(
            f"{c.a}/{c.b}",
            c.at,
            xytext=(6, 6),
            textcoords="offset points",
            color="red",
            fontsize="x-small",
            zorder=6,
        )
