"""The report's figures (PNG, matplotlib Agg), each from a loaded :class:`~cams.tools.run.Run`.

- ``terrain.png``: hillshaded terrain, prohibited zones with their ε margin and δ
  slow zone, hidden obstacles (found ones marked), planned paths, driven tracks,
  the stop and replan points, and contacts between robots (a red × with the pair's ids);
- ``motivation.png``: ALLIANCE motivation per robot and behaviour set with θ
  (:func:`cams.tools.motivation.plot_motivation`);
- ``timeline.png``: task holders over time, a Gantt chart;
- ``tracking-<robot>.png``: error posture (x_e, y_e, θ_e) of the true pose
  against the reference trajectory, and speed against v_max and v_I.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")  # files only, never a window
import matplotlib.pyplot as plt  # noqa: E402 (after the backend choice)
import numpy as np  # noqa: E402
from matplotlib.colors import LightSource  # noqa: E402

from cams.config.mission import Mission  # noqa: E402
from cams.motion.control import error_posture  # noqa: E402
from cams.motion.trajectory import Trajectory  # noqa: E402
from cams.net.messages import State  # noqa: E402
from cams.runtime.contact import contacts_of  # noqa: E402
from cams.team.alliance import Alliance, TeammateActivity  # noqa: E402
from cams.tools.motivation import plot_motivation  # noqa: E402
from cams.tools.run import Run, plan_trajectories  # noqa: E402
from cams.world.site import site_maps, zone_mask  # noqa: E402
from cams.world.terrain import terrain_from_mission  # noqa: E402

DPI = 100
#: Figure sizes in inches (pixels = inches * DPI), so tests can check the PNGs.
TERRAIN_SIZE = (8.0, 8.0)
TIMELINE_WIDTH, TIMELINE_ROW = 10.0, 0.6
TRACKING_SIZE = (10.0, 6.0)
MOTIVATION_WIDTH, MOTIVATION_PANEL = 10.0, 2.0
#: Events drawn as stop/replan points on the terrain, besides the plans' stop rows.
STOP_EVENTS = ("stop", "replan")


def tracking_series(states: Sequence[State], trajectories: Sequence[Trajectory]) -> np.ndarray:
    """(M, 6) rows t, x_e, y_e, θ_e, v, v_r for each state; errors NaN off every trajectory.

    The reference at a state's time is the newest trajectory that started by then;
    the error posture (5) is of the true pose against it while it runs.
    """
    trajectories = sorted(trajectories, key=lambda tr: tr.t_start)
    starts = [tr.t_start for tr in trajectories]
    out = np.full((len(states), 6), np.nan)
    for i, s in enumerate(states):
        out[i, 0], out[i, 4] = s.t, s.v
        k = int(np.searchsorted(starts, s.t, side="right")) - 1
        if k < 0 or s.t > trajectories[k].t_end:
            continue
        x, y, th, v, _ = trajectories[k].sample(s.t)
        out[i, 1:4] = error_posture((x, y, th), tuple(s.pose))
        out[i, 5] = v
    return out


# ---------------------------------------------------------------- figures
#: Qualitative maps whose colours, one after the other, stay distinct for 68 robots.
PALETTES = ("tab10", "Dark2", "tab20b", "tab20c", "Set1", "Accent")


def palette() -> list[tuple[float, ...]]:
    """Distinct colours in a fixed order: every colour of :data:`PALETTES`, none twice."""
    out: list[tuple[float, ...]] = []
    for name in PALETTES:
        for c in plt.get_cmap(name).colors:  # type: ignore[attr-defined]
            if all(max(abs(a - b) for a, b in zip(c[:3], o[:3], strict=True)) > 0.05 for o in out):
                out.append(tuple(c[:3]))
    return out


def _colours(run: Run) -> dict[str, Any]:
    colours = palette()
    return {r.id: colours[i % len(colours)] for i, r in enumerate(run.mission.robots)}


def _save(fig: plt.Figure, path: Path) -> Path:
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return path


def stop_points(run: Run, robot: str) -> list[tuple[float, float]]:
    """Where ``robot`` stopped to replan, each place once.

    Both the ends of its plans' stop segments and its stop/replan events (at the
    recorded pose) count, so the figure shows stops whichever way they were told.
    """
    points: dict[tuple[float, float], None] = {}
    for tr in plan_trajectories(run.plans.get(robot, [])):
        rows = tr.table
        for r, nxt in zip(rows, [*rows[1:], None], strict=True):
            if r.kind == "stop" and (nxt is None or nxt.kind != "stop"):
                points[(round(r.x, 3), round(r.y, 3))] = None
    states = run.states.get(robot, [])
    times = [s.t for s in states]
    for e in run.events:
        if e.robot == robot and e.event in STOP_EVENTS and states:
            pose = states[min(int(np.searchsorted(times, e.t)), len(states) - 1)].pose
            points[(round(pose[0], 3), round(pose[1], 3))] = None
    return list(points)


def plot_terrain(run: Run, path: Path) -> Path:
    """Hillshade with zones, hidden obstacles, planned paths, tracks and stop/replan points."""
    mission = run.mission
    terrain = terrain_from_mission(mission)
    p = mission.file.planner
    x0, y0, x1, y1 = terrain.extent
    extent = (x0, x1, y0, y1)  # matplotlib's order
    fig, ax = plt.subplots(figsize=TERRAIN_SIZE, dpi=DPI)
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
    colour = _colours(run)
    for r in mission.robots:
        c = colour[r.id]
        for k, tr in enumerate(plan_trajectories(run.plans.get(r.id, []))):
            q = tr.samples(np.linspace(tr.t_start, tr.t_end, 200))
            ax.plot(
                q[:, 0],
                q[:, 1],
                color=c,
                lw=0.9,
                ls="--",
                label=f"{r.id} planned" if k == 0 else None,
            )
        states = run.states.get(r.id, [])
        if states:
            track = np.array([s.pose[:2] for s in states])
            ax.plot(track[:, 0], track[:, 1], color=c, lw=1.8, label=f"{r.id} driven")
        ax.plot(r.start[0], r.start[1], marker="o", color=c, ms=7, mec="black")
        stops = stop_points(run, r.id)
        if stops:
            ax.scatter(
                *zip(*stops, strict=True),
                marker="X",
                s=70,
                color=c,
                edgecolors="black",
                zorder=5,
                label=f"{r.id} stop/replan",
            )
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
    if ax.get_legend_handles_labels()[0]:
        ax.legend(loc="upper right", fontsize="x-small", framealpha=0.8)
    fig.tight_layout()
    return _save(fig, path)


def thresholds(mission: Mission) -> dict[str, dict[str, float]]:
    """Robot → behaviour set (task id) → θ, as the robots' ALLIANCE engines use them."""
    return {
        r.id: {j: p.theta for j, p in Alliance.from_mission(mission, r.id).sets.items()}
        for r in mission.robots
    }


def plot_motivations(run: Run, path: Path) -> Path:
    """The motivation figure of the recorded activity broadcasts."""
    stream = [
        TeammateActivity(a.robot, a.t, a.task, a.progress, dict(a.motivation))
        for a in run.activities
    ]
    return plot_motivation(
        stream,
        path,
        thresholds(run.mission),
        width=MOTIVATION_WIDTH,
        panel_height=MOTIVATION_PANEL,
        dpi=DPI,
        title=f"ALLIANCE motivation, mission {run.mission.id} (recorded)",
    )


def holder_intervals(run: Run) -> dict[str, list[tuple[float, float, str]]]:
    """Task → (start, end, robot) intervals in which that robot had the task active."""
    out: dict[str, list[tuple[float, float, str]]] = {t.id: [] for t in run.mission.tasks}
    for robot, states in run.states.items():
        start = prev = None
        task = None
        for s in [*states, None]:
            current = s.task if s is not None else None
            if current != task:
                if task is not None and task in out and start is not None:
                    out[task].append((start, prev if prev is not None else start, robot))
                task, start = current, (s.t if s is not None else None)
            prev = s.t if s is not None else prev
    for spans in out.values():
        spans.sort()
    return out


def timeline_height(mission: Mission) -> float:
    """Inches of the timeline figure: a row per task."""
    return max(2.5, 1.2 + TIMELINE_ROW * len(mission.tasks))


def plot_timeline(run: Run, path: Path) -> Path:
    """Gantt chart of task holders: a colour per robot, takeovers and give-ups marked.

    Each task row has one lane per robot, so two robots holding a task at once
    show as two bars rather than one hiding the other.
    """
    tasks = [t.id for t in run.mission.tasks]
    colour = _colours(run)
    lane = {rid: i for i, rid in enumerate(colour)}
    h = 0.6 / max(len(lane), 1)
    spans = holder_intervals(run)
    fig, ax = plt.subplots(figsize=(TIMELINE_WIDTH, timeline_height(run.mission)), dpi=DPI)
    for row, tid in enumerate(tasks):
        for a, b, robot in spans[tid]:
            ax.barh(
                row - 0.3 + (lane.get(robot, 0) + 0.5) * h,
                max(b - a, 1e-3),
                left=a,
                height=h,
                color=colour.get(robot, "grey"),
                edgecolor="black",
                lw=0.4,
            )
            ax.text(  # the lane's label: colours alone cannot tell 64 robots apart
                a,
                row - 0.3 + (lane.get(robot, 0) + 0.5) * h,
                f" {robot}",
                va="center",
                ha="left",
                fontsize=max(4.0, min(8.0, 72 * h * TIMELINE_ROW)),
                clip_on=True,
            )
    finished = {t["id"]: t.get("finished") for t in run.summary.get("tasks", [])}
    for row, tid in enumerate(tasks):
        if finished.get(tid) is not None:
            ax.plot(finished[tid], row, marker="*", color="gold", mec="black", ms=12)
    marks = {"takeover": ("v", "takeover"), "give_up": ("x", "give-up")}
    seen: set[str] = set()
    for e in run.events:
        if e.event in marks and e.task in tasks:
            m, label = marks[e.event]
            ax.plot(
                e.t,
                tasks.index(e.task) + 0.42,
                marker=m,
                color="black",
                ms=7,
                label=None if label in seen else label,
                ls="none",
            )
            seen.add(label)
    for robot, c in colour.items():
        ax.barh(-10, 0, color=c, label=robot)  # legend entry only, off the chart
    ax.set_yticks(range(len(tasks)), tasks)
    ax.set_ylim(-0.6, len(tasks) - 0.4)
    ax.invert_yaxis()
    ax.set_xlim(0.0, max(float(run.summary.get("sim_time") or 0.0), 1.0))
    ax.set_xlabel("simulated time (s)   ★ task done")
    ax.set_title(f"{run.mission.id}: who holds which task")
    ax.grid(axis="x", alpha=0.3)
    ax.legend(
        loc="upper left",
        bbox_to_anchor=(1.0, 1.0),
        fontsize="small" if len(colour) <= 16 else "xx-small",
        ncol=1 + len(colour) // 24,
    )
    fig.tight_layout()
    return _save(fig, path)


def plot_tracking(run: Run, robot: str, path: Path) -> Path:
    """Error posture and speed of one robot against v_max and v_I (slow zone shaded)."""
    model = run.mission.model_of(robot)
    states = run.states.get(robot, [])
    series = tracking_series(states, plan_trajectories(run.plans.get(robot, [])))
    t = series[:, 0]
    fig, (ax_e, ax_th, ax_v) = plt.subplots(3, 1, sharex=True, figsize=TRACKING_SIZE, dpi=DPI)
    ax_e.plot(t, series[:, 1], label="x_e (m)")
    ax_e.plot(t, series[:, 2], label="y_e (m)")
    ax_e.set_ylabel("m")
    ax_th.plot(t, series[:, 3], color="tab:green", label="θ_e (rad)")
    ax_th.set_ylabel("rad")
    ax_v.plot(t, series[:, 4], color="black", lw=1.2, label="v")
    ax_v.plot(t, series[:, 5], color="tab:blue", lw=0.9, ls="--", label="v_r (reference)")
    ax_v.axhline(model.limits.v_max, color="red", lw=1.0, label="v_max")
    ax_v.axhline(model.safety.v_safe, color="orange", lw=1.0, ls="-.", label="v_I")
    if states:
        site = site_maps(run.mission, model, include_hidden=False)
        xy = np.array([s.pose[:2] for s in states])
        slow = np.asarray(site.at(site.slow_zone, xy[:, 0], xy[:, 1]), dtype=float)
        ax_v.fill_between(
            t,
            0,
            model.limits.v_max,
            where=slow > 0,
            color="orange",
            alpha=0.2,
            lw=0,
            label="in slow zone (v ≤ v_I)",
        )
    ax_v.set_ylabel("m/s")
    ax_v.set_xlabel("simulated time (s)")
    for ax in (ax_e, ax_th, ax_v):
        ax.grid(alpha=0.3)
        ax.legend(loc="upper left", bbox_to_anchor=(1.0, 1.0), fontsize="x-small")
    ax_e.set_title(f"{robot}: tracking error of the true pose, and speed")
    fig.tight_layout()
    return _save(fig, path)


# ---------------------------------------------------------------- tables
