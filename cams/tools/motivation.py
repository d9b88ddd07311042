"""The motivation figure: ALLIANCE motivation over time per robot and behaviour set.

Drawn the way Parker's papers show it: one panel per robot, one line per
behaviour set, the threshold theta dashed, and a bar under the lines where a
set is active. The input is a stream of :class:`cams.team.alliance.TeammateActivity`
— what robots broadcast — so the same function draws an engine run
(:class:`cams.team.teamsim.TeamSim` trace) or a recorded mission's activity messages.
"""

from __future__ import annotations

import operator
from collections import defaultdict
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")  # files only, never a window
import matplotlib.pyplot as plt  # noqa: E402 (after the backend choice)
import numpy as np  # noqa: E402
from matplotlib.artist import Artist  # noqa: E402

from cams.config.mission import load_mission  # noqa: E402
from cams.team.alliance import TeammateActivity  # noqa: E402
from cams.team.teamsim import TeamSim  # noqa: E402

#: How far above the highest threshold the panels reach; an active set's motivation
#: keeps growing past theta and would flatten everything else.
HEADROOM = 1.5


def plot_motivation(
    activities: Iterable[TeammateActivity],
    path: str | Path,
    thresholds: Mapping[str, Mapping[str, float]],
    *,
    width: float = 10.0,
    panel_height: float = 2.0,
    dpi: int = 100,
    title: str = "",
) -> Path:
    """Write the PNG of motivation over time; return its path.

    Args:
        activities: activity messages of any robots, in any order.
        path: the PNG to write.
        thresholds: robot → task → theta; also fixes which robots get a panel
            and in which order.
        width: inches; the image is ``width * dpi`` pixels wide.
        panel_height: inches per robot; the image is
            ``len(thresholds) * panel_height * dpi`` pixels high.
        dpi: pixels per inch.
        title: figure title.
    """
    if not thresholds:
        raise ValueError("plot_motivation: no robots to draw (thresholds is empty)")
    series: dict[str, list[TeammateActivity]] = defaultdict(list)
    for a in activities:
        series[a.robot].append(a)
    robots = list(thresholds)
    tasks = sorted({j for sets in thresholds.values() for j in sets})
    colour = {j: plt.get_cmap("tab10")(i % 10) for i, j in enumerate(tasks)}
    top = HEADROOM * max(th for sets in thresholds.values() for th in sets.values())
    fig, axes = plt.subplots(
        len(robots),
        1,
        sharex=True,
        squeeze=False,
        figsize=(width, panel_height * len(robots)),
        dpi=dpi,
    )
    for ax, robot in zip(axes[:, 0], robots, strict=True):
        msgs = sorted(series.get(robot, []), key=lambda a: a.time)
        motivation_panel(ax, msgs, thresholds[robot], colour, top)
        ax.set_ylim(-0.12 * top, top)
        ax.set_ylabel(f"{robot}\nmotivation")
        ax.grid(alpha=0.3)
        ax.legend(loc="upper left", fontsize="x-small", ncol=min(4, len(thresholds[robot])))
    axes[-1, 0].set_xlabel("simulated time (s)   dashed: threshold θ   bars: active set")
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=dpi)
    plt.close(fig)
    return out


def motivation_panel(
    ax: plt.Axes,
    msgs: Sequence[TeammateActivity],
    sets: Mapping[str, float],
    colour: Mapping[str, Any],
    top: float,
) -> list[Artist]:
    """Draw one robot's panel: a line per set (clipped at ``top``), θ dashed, active bars.

    Args:
        ax: the panel.
        msgs: the robot's activity messages, in time order.
        sets: behaviour set (task id) → θ, the sets to draw.
        colour: set → colour.
        top: the panel's upper limit; the bars lie below zero.

    Returns:
        The artists drawn, so a caller may redraw them alone.
    """
    times = [a.time for a in msgs]
    values = np.minimum(motivation_matrix([a.motivations for a in msgs], list(sets)), top)
    out: list[Artist] = []
    for k, j in enumerate(sets):
        out += ax.plot(times, values[:, k], color=colour[j], lw=1.4, label=j)
        if bar := _active_bar(ax, msgs, j, colour[j]):
            out.append(bar)
    across = ax.get_yaxis_transform()  # x in axes coordinates: the whole width
    thetas = ax.hlines(list(sets.values()), 0.0, 1.0, transform=across, lw=0.8, linestyles="--")
    thetas.set_color([colour[j] for j in sets])
    return [*out, thetas]


def motivation_matrix(
    motivations: Sequence[Mapping[str, float]], sets: Sequence[str]
) -> np.ndarray:
    """(messages × sets) of each message's motivation per set, 0 where it has none."""
    if not sets:
        return np.zeros((len(motivations), 0))
    pick = operator.itemgetter(*sets)  # one C call a message while every set is there
    rows = []
    for m in motivations:
        try:
            row = pick(m)
        except KeyError:  # a message that carries only some sets
            row = tuple(m.get(j, 0.0) for j in sets)
        rows.append(row if len(sets) > 1 else (row,))
    return np.array(rows, dtype=float).reshape(len(motivations), len(sets))


def _active_bar(
    ax: plt.Axes, msgs: Sequence[TeammateActivity], task: str, colour: object
) -> Artist | None:
    """A band below zero over every interval in which ``task`` was the active set."""
    spans = []
    start = None
    for a, nxt in zip(msgs, [*msgs[1:], None], strict=False):  # no messages: no band
        if a.task == task and start is None:
            start = a.time
        if start is not None and (nxt is None or nxt.task != task):
            end = nxt.time if nxt is not None else a.time
            spans.append((start, end - start))
            start = None
    if not spans:
        return None
    # x in data, y in axes coordinates: the bottom 8 % of the panel, as axvspan would
    return ax.broken_barh(
        spans, (0.0, 0.08), color=colour, lw=0, transform=ax.get_xaxis_transform()
    )


def motivation_of_mission(
    mission_path: str | Path,
    out: str | Path,
    *,
    until: float | None = None,
    fail_at: Mapping[str, float] | None = None,
    liveliness: bool = False,
) -> Path:
    """Run the mission's ALLIANCE engines alone (:class:`TeamSim`) and draw the figure.

    Args:
        mission_path: a mission file.
        out: the PNG to write.
        until: simulated seconds to run (default: the mission's time limit).
        fail_at: robot → time it falls silent, to show a takeover.
        liveliness: whether teammates also learn of a failure by liveliness.
    """
    mission = load_mission(mission_path)
    unknown = sorted(set(fail_at or {}) - {r.id for r in mission.robots})
    if unknown:
        raise ValueError(
            f"{mission_path}: no robot {', '.join(map(repr, unknown))} to fail "
            f"(robots: {', '.join(r.id for r in mission.robots)})"
        )
    sim = TeamSim.from_mission(mission, fail_at=fail_at or {}, liveliness=liveliness)
    run = sim.run(until if until is not None else mission.file.mission.time_limit)
    thresholds = {r: {j: p.theta for j, p in e.sets.items()} for r, e in sim.engines.items()}
    return plot_motivation(
        run.trace, out, thresholds, title=f"ALLIANCE motivation, mission {mission.id} (engine run)"
    )
