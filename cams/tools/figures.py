"""The report's shared drawing rules, its motivation and timeline figures (PNG, matplotlib Agg).

What every figure shares: the resolution, the :data:`FLEET` size past which the
figures change to read at fleet size, the pixel :data:`BUDGET` no figure exceeds
and the robots' colours. The figures, each from a loaded :class:`~cams.tools.run.Run`:

- ``motivation.png`` of a small team: ALLIANCE motivation per robot and behaviour
  set with θ (:func:`cams.tools.motivation.plot_motivation`); a fleet's is
  :mod:`cams.tools.fleet_view`;
- ``timeline.png``: task holders over time, a Gantt chart;
- ``terrain.png`` is :mod:`cams.tools.terrain_map`, the per-robot figures
  :mod:`cams.tools.robot_figure`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")  # files only, never a window
import matplotlib.pyplot as plt  # noqa: E402 (after the backend choice)

from cams.config.mission import Mission  # noqa: E402
from cams.team.alliance import Alliance, TeammateActivity  # noqa: E402
from cams.tools.motivation import plot_motivation  # noqa: E402
from cams.tools.run import Run  # noqa: E402

DPI = 100
#: Teams of more robots than this get the fleet figures: ids on the map rather than a
#: legend entry per robot, one motivation view of the fleet, a page per robot. Eight
#: is where a legend of three entries a robot stops fitting beside an 8-inch map.
FLEET = 8
#: No figure of the report is wider or taller than this, in pixels (width, height).
BUDGET = (1600, 1800)
#: Figure sizes in inches (pixels = inches * DPI), so tests can check the PNGs.
TIMELINE_WIDTH, TIMELINE_ROW = 10.0, 0.6
MOTIVATION_WIDTH, MOTIVATION_PANEL = 10.0, 2.0


def is_fleet(robots: int) -> bool:
    """Whether a team of ``robots`` gets the fleet figures (more than :data:`FLEET`)."""
    return robots > FLEET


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


def timeline_row(mission: Mission) -> float:
    """Inches of a task's row: :data:`TIMELINE_ROW`, less where that would pass the budget."""
    room = BUDGET[1] / DPI - 1.2
    return min(TIMELINE_ROW, room / max(len(mission.tasks), 1))


def timeline_height(mission: Mission) -> float:
    """Inches of the timeline figure: a row per task."""
    return max(2.5, 1.2 + timeline_row(mission) * len(mission.tasks))


def _lanes(run: Run, spans: dict[str, list[tuple[float, float, str]]]) -> dict[str, dict[str, int]]:
    """Task → robot → lane in the task's row.

    A lane per robot of the team, or for a fleet a lane per robot that held that
    task for more than a tick, in the order they first held it.
    """
    team = {r.id: i for i, r in enumerate(run.mission.robots)}
    if not is_fleet(len(team)):
        return {tid: team for tid in spans}
    tick = run.mission.file.mission.tick
    out: dict[str, dict[str, int]] = {}
    for tid, rows in spans.items():
        held: dict[str, float] = {}
        for a, b, robot in rows:
            held[robot] = held.get(robot, 0.0) + b - a
        # as the summary's holders: a claim lost in a tie within a tick gets no lane
        out[tid] = {r: i for i, r in enumerate(r for r, d in held.items() if d > tick * 1.001)}
    return out


def plot_timeline(run: Run, path: Path) -> Path:
    """Gantt chart of task holders: a colour per robot, takeovers and give-ups marked.

    Each task row has a lane per robot (a fleet's: per robot that held it), so two
    robots holding a task at once show as two bars rather than one hiding the other.
    A fleet's bars are labelled where the label fits, and there is no robot legend.
    """
    tasks = [t.id for t in run.mission.tasks]
    fleet = is_fleet(len(run.mission.robots))
    colour = _colours(run)
    spans = holder_intervals(run)
    lanes = _lanes(run, spans)
    row_inches = timeline_row(run.mission)
    end = max(float(run.summary.get("sim_time") or 0.0), 1.0)
    fig, ax = plt.subplots(figsize=(TIMELINE_WIDTH, timeline_height(run.mission)), dpi=DPI)
    px_per_s = 0.8 * TIMELINE_WIDTH * DPI / end  # about: the axes take 80 % of the width
    for row, tid in enumerate(tasks):
        lane = lanes[tid]
        h = min(0.6 / max(len(lane), 1), 0.3)
        size = max(4.0, min(8.0, 72 * h * row_inches))
        for a, b, robot in spans[tid]:
            if robot not in lane:
                continue
            y = row - 0.5 * h * len(lane) + (lane.get(robot, 0) + 0.5) * h
            ax.barh(
                y,
                max(b - a, 1e-3),
                left=a,
                height=h,
                color=colour.get(robot, "grey"),
                edgecolor="black",
                lw=0.4,
            )
            if fleet and (b - a) * px_per_s < 0.6 * size * DPI / 72 * (len(robot) + 1):
                continue  # a fleet's bar too short for its label: the robot page tells
            ax.text(  # the lane's label: colours alone cannot tell 64 robots apart
                a,
                y,
                f" {robot}",
                va="center",
                ha="left",
                fontsize=size,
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
    for robot, c in [] if fleet else colour.items():
        ax.barh(-10, 0, color=c, label=robot)  # legend entry only, off the chart
    ax.set_yticks(range(len(tasks)), tasks)
    ax.set_ylim(-0.6, len(tasks) - 0.4)
    ax.invert_yaxis()
    ax.set_xlim(0.0, end)
    ax.set_xlabel("simulated time (s)   ★ task done")
    ax.set_title(f"{run.mission.id}: who holds which task")
    ax.grid(axis="x", alpha=0.3)
    if fleet:
        ax.tick_params(axis="y", labelsize=max(4.0, min(10.0, 40 * row_inches)))
        if seen:
            ax.legend(loc="upper right", fontsize="small", framealpha=0.8)
    else:
        ax.legend(
            loc="upper left",
            bbox_to_anchor=(1.0, 1.0),
            fontsize="small" if len(colour) <= 16 else "xx-small",
            ncol=1 + len(colour) // 24,
        )
    fig.tight_layout()
    return _save(fig, path)


# ---------------------------------------------------------------- tables
