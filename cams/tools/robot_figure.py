"""Per-robot figures from one template: ``tracking-<robot>.png``, a fleet's ``robot-<robot>.png``.

The tracking panels show the error posture (x_e, y_e, θ_e) of the true pose
against the reference trajectory, and the speed against v_max and v_I with the
slow zone shaded. A fleet's robot page adds, on top, the robot's ALLIANCE
motivation for the sets that mattered to it (those it made active, then the
highest against θ; at most :data:`MOST_SETS`).

Drawing 64 such figures afresh costs most of a second each, nearly all of it
laying out the same axes, ticks and legends again. The template lays them out
once, with the time axis of the whole run, and for each robot draws only what
is its own — its lines, y axes, legend and title — over the saved background
(matplotlib's blitting), then writes the pixels.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")  # files only, never a window
import matplotlib.pyplot as plt  # noqa: E402 (after the backend choice)
import numpy as np  # noqa: E402
from matplotlib.artist import Artist  # noqa: E402
from matplotlib.patches import Patch  # noqa: E402
from PIL import Image  # noqa: E402

from cams.motion.trajectory import Trajectory  # noqa: E402
from cams.net.messages import State  # noqa: E402
from cams.team.alliance import TeammateActivity  # noqa: E402
from cams.tools.figures import DPI, thresholds  # noqa: E402
from cams.tools.motivation import HEADROOM, motivation_matrix, motivation_panel  # noqa: E402
from cams.tools.run import Run, plan_trajectories  # noqa: E402
from cams.world.site import site_maps  # noqa: E402

#: Inches (pixels = inches * DPI): the tracking figure, and a fleet robot's page figure.
TRACKING_SIZE = (10.0, 6.0)
ROBOT_SIZE = (10.0, 8.0)
MOST_SETS = 8  # behaviour sets drawn on a robot's motivation panel


def tracking_series(states: Sequence[State], trajectories: Sequence[Trajectory]) -> np.ndarray:
    """(M, 6) rows t, x_e, y_e, θ_e, v, v_r for each state; errors NaN off every trajectory.

    The reference at a state's time is the newest trajectory that started by then;
    the error posture (5) is of the true pose against it while it runs.
    """
    trajectories = sorted(trajectories, key=lambda tr: tr.t_start)
    starts = [tr.t_start for tr in trajectories]
    out = np.full((len(states), 6), np.nan)
    if not states:
        return out
    t = np.array([s.t for s in states], dtype=float)
    pose = np.array([s.pose[:3] for s in states], dtype=float)
    out[:, 0] = t
    out[:, 4] = [s.v for s in states]
    which = np.searchsorted(starts, t, side="right") - 1
    for k in np.unique(which[which >= 0]):
        rows = np.flatnonzero((which == k) & (t <= trajectories[k].t_end))
        if not rows.size:
            continue
        ref = trajectories[k].samples(t[rows])
        dx, dy = ref[:, 0] - pose[rows, 0], ref[:, 1] - pose[rows, 1]
        c, s = np.cos(pose[rows, 2]), np.sin(pose[rows, 2])
        out[rows, 1] = c * dx + s * dy  # the error posture (5), as error_posture
        out[rows, 2] = -s * dx + c * dy
        out[rows, 3] = np.pi - np.mod(np.pi - (ref[:, 2] - pose[rows, 2]), 2 * np.pi)
        out[rows, 5] = ref[:, 3]
    return out


def sets_shown(
    msgs: Sequence[TeammateActivity], sets: dict[str, float], most: int = MOST_SETS
) -> dict[str, float]:
    """The sets worth a line: those made active, then the highest peaks against θ."""
    names = [j for j, th in sets.items() if th > 0]
    peaks = motivation_matrix([a.motivations for a in msgs], names).max(axis=0, initial=0.0)
    peak = {j: p / sets[j] for j, p in zip(names, peaks, strict=True)}
    active = {a.task for a in msgs}
    ranked = sorted(sets, key=lambda j: (j not in active, -peak.get(j, 0.0)))
    chosen = [j for j in ranked if j in active or peak.get(j, 0.0) > 0.0][:most]
    return {j: sets[j] for j in sets if j in chosen}


def _limits(values: np.ndarray, floor: float = 0.05) -> tuple[float, float]:
    """Limits of a y axis around the finite values, at least ±``floor`` wide, 5 % margin."""
    finite = values[np.isfinite(values)]
    lo, hi = (float(finite.min()), float(finite.max())) if finite.size else (0.0, 0.0)
    mid, half = (lo + hi) / 2, max((hi - lo) / 2, floor)
    return mid - 1.05 * half, mid + 1.05 * half


class RobotFigures:
    """Draws one robot after another on one laid-out figure.

    Args:
        run: the recorded run.
        motivation: add the motivation panel on top (a fleet's robot pages).
    """

    def __init__(self, run: Run, *, motivation: bool):
        self.run = run
        self.motivation = motivation
        self.thresholds = thresholds(run.mission) if motivation else {}
        self.activities: dict[str, list[TeammateActivity]] = defaultdict(list)
        for a in sorted(run.activities, key=lambda a: a.t):
            self.activities[a.robot].append(
                TeammateActivity(a.robot, a.t, a.task, a.progress, dict(a.motivation))
            )
        self._sites: dict[str, Any] = {}
        n = 4 if motivation else 3
        size = ROBOT_SIZE if motivation else TRACKING_SIZE
        self.fig, axes = plt.subplots(n, 1, sharex=True, figsize=size, dpi=DPI)
        top = 0.93 if motivation else 0.92
        self.fig.subplots_adjust(left=0.08, right=0.82, top=top, bottom=0.09, hspace=0.12)
        self.ax_m = axes[0] if motivation else None
        self.ax_e, self.ax_th, self.ax_v = axes[-3:]
        end = max(float(run.summary.get("sim_time") or 0.0), 1.0)
        self.ax_v.set_xlim(0.0, end)
        self.ax_v.set_xlabel(
            "simulated time (s)" + ("   dashed: threshold θ   bars: active set" * motivation)
        )
        self.x_e = self.ax_e.plot([], [], label="x_e (m)")[0]
        self.y_e = self.ax_e.plot([], [], label="y_e (m)")[0]
        self.th_e = self.ax_th.plot([], [], color="tab:green", label="θ_e (rad)")[0]
        self.v = self.ax_v.plot([], [], color="black", lw=1.2, label="v")[0]
        self.v_r = self.ax_v.plot(
            [], [], color="tab:blue", lw=0.9, ls="--", label="v_r (reference)"
        )[0]
        self.v_max = self.ax_v.axhline(0.0, color="red", lw=1.0, label="v_max")
        self.v_safe = self.ax_v.axhline(0.0, color="orange", lw=1.0, ls="-.", label="v_I")
        slow = Patch(color="orange", alpha=0.2, lw=0, label="in slow zone (v ≤ v_I)")
        # the units as text of the figure: part of the background, not of a y axis redrawn
        for ax, unit in ((self.ax_e, "m"), (self.ax_th, "rad"), (self.ax_v, "m/s")):
            box = ax.get_position()
            self.fig.text(0.015, (box.y0 + box.y1) / 2, unit, rotation=90, va="center")
        legends = {self.ax_e: None, self.ax_th: None, self.ax_v: [*self.ax_v.lines, slow]}
        for ax, handles in legends.items():
            ax.legend(
                handles=handles, loc="upper left", bbox_to_anchor=(1.0, 1.0), fontsize="x-small"
            )
        models = [run.mission.model_of(r.id) for r in run.mission.robots]
        fastest = max((s.v for states in run.states.values() for s in states), default=0.0)
        self.ax_v.set_ylim(0.0, 1.08 * max([fastest, *(m.limits.v_max for m in models)]))
        self.top = HEADROOM * max(
            (th for sets in self.thresholds.values() for th in sets.values()), default=1.0
        )
        if self.ax_m is not None:
            self.ax_m.set_ylim(-0.12 * self.top, self.top)
            box = self.ax_m.get_position()
            self.fig.text(0.015, (box.y0 + box.y1) / 2, "motivation", rotation=90, va="center")
        for ax in axes:
            ax.grid(alpha=0.3)
        self.errors = [self.ax_e, self.ax_th]  # the only axes whose limits are the robot's
        for ax in self.errors:
            ax.yaxis.set_animated(True)
        self.own: list[Artist] = [self.x_e, self.y_e, self.th_e, self.v, self.v_r]
        self.own += [self.v_max, self.v_safe]
        for artist in self.own:
            artist.set_animated(True)
        self.title = self.fig.suptitle("", animated=True)
        self.fig.canvas.draw()
        self.background = self.fig.canvas.copy_from_bbox(self.fig.bbox)

    def write(self, robot: str, path: Path) -> Path:
        """Draw ``robot`` over the background and write the PNG; return its path."""
        run = self.run
        model = run.mission.model_of(robot)
        states = run.states.get(robot, [])
        series = tracking_series(states, plan_trajectories(run.plans.get(robot, [])))
        t = series[:, 0]
        for line, col in ((self.x_e, 1), (self.y_e, 2), (self.th_e, 3), (self.v, 4), (self.v_r, 5)):
            line.set_data(t, series[:, col])
        self.v_max.set_ydata([model.limits.v_max] * 2)
        self.v_safe.set_ydata([model.safety.v_safe] * 2)
        self.ax_e.set_ylim(*_limits(series[:, 1:3]))
        self.ax_th.set_ylim(*_limits(series[:, 3]))
        extra = self._slow_zone(robot, states, t, model)
        what = "tracking error of the true pose, and speed"
        if self.ax_m is not None:
            extra += self._motivation(robot)
            what = "motivation, " + what
        self.title.set_text(f"{robot}: {what}")
        canvas = self.fig.canvas
        canvas.restore_region(self.background)
        for ax in self.errors:
            ax.draw_artist(ax.yaxis)
        for a in [*extra, *self.own]:
            a.axes.draw_artist(a)
        self.fig.draw_artist(self.title)
        for a in extra:
            a.remove()
        width, height = canvas.get_width_height()
        pixels = Image.frombuffer(  # opaque: RGB, a quarter fewer bytes to deflate
            "RGBA", (width, height), canvas.buffer_rgba(), "raw", "RGBA", 0, 1
        ).convert("RGB")
        pixels.save(path, compress_level=1)  # a fast deflate: the pages are many
        return path

    def _slow_zone(
        self, robot: str, states: Sequence[State], t: np.ndarray, model: Any
    ) -> list[Artist]:
        if not states:
            return []
        name = next(r.model for r in self.run.mission.robots if r.id == robot)
        if name not in self._sites:  # a robot model's maps serve each robot of that model
            self._sites[name] = site_maps(self.run.mission, model, include_hidden=False)
        site = self._sites[name]
        xy = np.array([s.pose[:2] for s in states])
        slow = np.asarray(site.at(site.slow_zone, xy[:, 0], xy[:, 1]), dtype=float)
        shade = self.ax_v.fill_between(
            t, 0, model.limits.v_max, where=slow > 0, color="orange", alpha=0.2, lw=0
        )
        return [shade]

    def _motivation(self, robot: str) -> list[Artist]:
        ax = self.ax_m
        assert ax is not None
        msgs = self.activities.get(robot, [])
        sets = self.thresholds.get(robot, {})
        shown = sets_shown(msgs, sets)
        colour = {j: plt.get_cmap("tab10")(i % 10) for i, j in enumerate(shown)}
        drawn = motivation_panel(ax, msgs, shown, colour, self.top)
        others = len(sets) - len(shown)
        names = [f"{len(shown)} of {len(sets)} sets:"] if others else []
        names += [f"— {j}" for j in shown]
        inks = ["black"] * bool(others) + [colour[j] for j in shown]
        labels = [  # a legend of coloured names: the robot's own, drawn with its lines
            ax.text(
                1.01,
                0.97 - 0.11 * i,
                name,
                color=ink,
                fontsize="x-small",
                transform=ax.transAxes,
                va="top",
            )
            for i, (name, ink) in enumerate(zip(names, inks, strict=True))
        ]
        for a in drawn:
            a.set_animated(True)
        return [*drawn, *labels]

    def close(self) -> None:
        """Free the figure."""
        plt.close(self.fig)
