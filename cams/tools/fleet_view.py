"""A fleet's ``motivation.png``: the whole team's ALLIANCE activity in one view.

A panel per robot (the small team's figure, :mod:`cams.tools.motivation`) is
12 800 pixels tall at 64 robots. The fleet view folds it into a row per robot
over the run's time: a cell is coloured by the behaviour of the robot's active
set (the task's id written over spans long enough to hold it); while the robot
is idle, grey, darker as its highest motivation nears its threshold θ (the
impatience that will make it act); after a robot fell silent (it was not alive
at the end), dark red. Each robot's own lines are on its page
(:mod:`cams.tools.robot_figure`). Each robot shows its last activity message
until the next: robots need not broadcast every tick.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # files only, never a window
import matplotlib.pyplot as plt  # noqa: E402 (after the backend choice)
import numpy as np  # noqa: E402
from matplotlib.patches import Patch  # noqa: E402

from cams.net.messages import Activity  # noqa: E402
from cams.tools.figures import BUDGET, DPI, _save, thresholds  # noqa: E402
from cams.tools.motivation import motivation_matrix  # noqa: E402
from cams.tools.run import Run  # noqa: E402

#: Inches: the view's width, a robot's row at most, and the margins' height.
VIEW_WIDTH, VIEW_ROW, VIEW_MARGINS = 12.0, 0.18, 1.9
BINS = 800  # time columns of the view
IDLE, SILENT, UNKNOWN = -1, -2, -3  # cell codes besides a behaviour's index
SILENT_COLOUR = (0.45, 0.05, 0.05)


def view_size(robots: int) -> tuple[float, float]:
    """Inches (width, height) of the fleet view for ``robots`` rows, within the budget."""
    row = min(VIEW_ROW, (BUDGET[1] / DPI - VIEW_MARGINS) / max(robots, 1))
    return VIEW_WIDTH, VIEW_MARGINS + row * robots


def activity_cells(run: Run, times: np.ndarray) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """Each robot's state at each of ``times``, from its latest activity message then.

    Returns:
        (codes, urge, behaviours): codes (robots × times) the index in ``behaviours``
        of the active set's behaviour, or IDLE, SILENT (after the last message of a
        robot that was not alive at the end) or UNKNOWN (before its first message);
        urge (robots × times) the highest motivation / θ, 0..1, where idle.
    """
    mission = run.mission
    behaviour_of = {t.id: t.behavior for t in mission.tasks}
    behaviours = list(dict.fromkeys(t.behavior for t in mission.tasks))
    theta = thresholds(mission)
    alive = {r["id"]: r.get("alive", True) for r in run.summary.get("robots", [])}
    per_robot = activities_of(run)
    codes = np.full((len(per_robot), len(times)), UNKNOWN, dtype=int)
    urge = np.zeros(codes.shape)
    for i, (robot, msgs) in enumerate(per_robot.items()):
        if not msgs:
            continue
        sets = [j for j, th in theta.get(robot, {}).items() if th > 0]
        level = motivation_matrix([a.motivation for a in msgs], sets)
        level = (level / np.array([theta[robot][j] for j in sets])).max(axis=1, initial=0.0)
        code = []
        for a in msgs:
            name = None if a.task is None else behaviour_of.get(a.task) or a.behavior or a.task
            if name is not None and name not in behaviours:
                behaviours.append(name)
            code.append(IDLE if name is None else behaviours.index(name))
        code_of = np.asarray(code)
        level[code_of != IDLE] = 0.0
        k = np.searchsorted([a.t for a in msgs], times, side="right") - 1
        seen = k >= 0
        codes[i, seen] = code_of[k[seen]]
        urge[i, seen] = np.clip(level[k[seen]], 0.0, 1.0)
        if not alive.get(robot, True):
            codes[i, times > msgs[-1].t] = SILENT
    return codes, urge, behaviours


def activities_of(run: Run) -> dict[str, list[Activity]]:
    """Robot → its activity messages in time order, every robot of the mission first."""
    out: dict[str, list[Activity]] = {r.id: [] for r in run.mission.robots}
    for a in run.activities:
        out.setdefault(a.robot, []).append(a)
    for msgs in out.values():
        msgs.sort(key=lambda a: a.t)
    return out


def _colour_of(behaviours: list[str]) -> dict[int, tuple[float, ...]]:
    cmap = plt.get_cmap("tab10")
    return {i: tuple(cmap(i % 10)[:3]) for i in range(len(behaviours))}


def plot_fleet_view(run: Run, path: Path) -> Path:
    """Write the fleet view (module docstring) and return its path."""
    robots = [r.id for r in run.mission.robots]
    end = max(float(run.summary.get("sim_time") or 0.0), 1.0)
    edges = np.linspace(0.0, end, BINS + 1)
    times = 0.5 * (edges[:-1] + edges[1:])
    codes, urge, behaviours = activity_cells(run, times)
    colour = _colour_of(behaviours)
    rgb = np.ones((*codes.shape, 3))
    grey = 1.0 - 0.65 * urge
    idle = codes == IDLE
    rgb[idle] = np.stack([grey[idle]] * 3, axis=-1)
    rgb[codes == SILENT] = SILENT_COLOUR
    for i, c in colour.items():
        rgb[codes == i] = c
    width, height = view_size(len(robots))
    fig, ax = plt.subplots(figsize=(width, height), dpi=DPI)
    fig.subplots_adjust(left=0.1, right=0.98, top=1 - 0.55 / height, bottom=1.35 / height)
    ax.imshow(
        rgb, aspect="auto", interpolation="nearest", extent=(0.0, end, len(robots) - 0.5, -0.5)
    )
    row_inches = (height - VIEW_MARGINS) / max(len(robots), 1)
    size = max(4.0, min(8.0, 50 * row_inches))
    _task_labels(ax, activities_of(run), end, size)
    ax.set_yticks(range(len(robots)), robots, fontsize=size)
    ax.set_xlim(0.0, end)
    ax.set_xlabel("simulated time (s)")
    ax.set_title(
        f"ALLIANCE activity, mission {run.mission.id} (recorded): the active set's behaviour "
        "and task; idle grey, darker as the highest motivation nears θ",
        fontsize="small",
    )
    handles = [Patch(color=colour[i], label=b) for i, b in enumerate(behaviours)]
    handles += [
        Patch(
            facecolor=(1.0 - 0.65 * u,) * 3,
            edgecolor="grey",
            label=f"idle, motivation {u:.0%} of θ",
        )
        for u in (0.0, 0.5, 1.0)
    ]
    if (codes == SILENT).any():
        handles.append(Patch(color=SILENT_COLOUR, label="silent (not alive at the end)"))
    ax.legend(
        handles=handles,
        loc="upper center",
        bbox_to_anchor=(0.5, -0.55 / (height - VIEW_MARGINS) - 0.02),
        ncol=min(4, len(handles)),
        fontsize="small",
        frameon=False,
    )
    return _save(fig, path)


def _task_labels(
    ax: plt.Axes, per_robot: dict[str, list[Activity]], end: float, size: float
) -> None:
    """The active task's id over each span of one task long enough to hold it."""
    px_per_s = 0.88 * VIEW_WIDTH * DPI / end
    for row, msgs in enumerate(per_robot.values()):
        start = None
        for a, nxt in zip(msgs, [*msgs[1:], None], strict=False):
            if a.task is not None and start is None:
                start = a.t
            if start is not None and (nxt is None or nxt.task != a.task):
                stop = nxt.t if nxt is not None else min(end, a.t)
                wide = (stop - start) * px_per_s >= 0.6 * size * DPI / 72 * (len(a.task or "") + 1)
                if a.task and wide:
                    ax.text(
                        start,
                        row,
                        f" {a.task}",
                        va="center",
                        ha="left",
                        fontsize=size,
                        color="white",
                        clip_on=True,
                    )
                start = None if nxt is None or nxt.task is None else nxt.t
