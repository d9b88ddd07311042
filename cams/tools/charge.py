"""The report's battery figure and table: each robot's charge over time, the chargers' occupancy.

``charge.png`` (only for a mission with robots that run on a battery): a panel
per such robot with its state of charge from its states, the ``reserve``
(dashed) and ``recharge_to`` (dotted), its time on a charger shaded and where
it went flat marked (red ×); a last panel shows how many robots charge at each
charger over time against its slots. Charging is read from the robots'
``charging`` events up to the ``charged``, ``recharge_failed`` or ``depleted``
event that ends it.
"""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")  # files only, never a window
import matplotlib.pyplot as plt  # noqa: E402 (after the backend choice)

from cams.tools.figures import DPI, _colours, _save  # noqa: E402
from cams.tools.run import Run  # noqa: E402

CHARGE_WIDTH, CHARGE_PANEL = 10.0, 1.6
ENDS = ("charged", "recharge_failed", "depleted")


def charging_spans(run: Run) -> dict[str, list[tuple[float, float, str]]]:
    """Robot → (start, end, charger) of every stretch it spent charging."""
    out: dict[str, list[tuple[float, float, str]]] = defaultdict(list)
    open_: dict[str, tuple[float, str]] = {}
    end_of_run = float(run.summary.get("sim_time") or 0.0)
    for e in sorted(run.events, key=lambda e: e.t):
        detail = e.detail or {}
        if e.event == "charging":
            open_[e.robot] = (e.t, str(detail.get("charger")))
        elif e.event in (*ENDS, "recharge") and e.robot in open_:
            start, charger = open_.pop(e.robot)
            out[e.robot].append((start, e.t, charger))
    for robot, (start, charger) in open_.items():
        out[robot].append((start, max(end_of_run, start), charger))
    return out


def battery_robots(run: Run) -> list[str]:
    """The robots whose model has a ``[battery]``, in mission order."""
    return [r.id for r in run.mission.robots if run.mission.model_of(r.id).battery is not None]


def plot_charge(run: Run, path: Path) -> Path | None:
    """The battery figure (module docstring); None when no robot has a battery."""
    robots = battery_robots(run)
    if not robots:
        return None
    chargers = run.mission.file.chargers
    fig, axes = plt.subplots(
        len(robots) + 1,
        1,
        figsize=(CHARGE_WIDTH, CHARGE_PANEL * (len(robots) + 1) + 0.6),
        dpi=DPI,
        sharex=True,
        squeeze=False,
    )
    colour = _colours(run)
    spans = charging_spans(run)
    flat = {e.robot: e.t for e in run.events if e.event == "depleted"}
    for ax, robot in zip(axes[:-1, 0], robots, strict=True):
        battery = run.mission.model_of(robot).battery
        assert battery is not None
        states = [s for s in run.states.get(robot, []) if s.charge is not None]
        ax.plot([s.t for s in states], [s.charge for s in states], color=colour[robot], lw=1.2)
        ax.axhline(battery.reserve, color="black", ls="--", lw=0.8)
        ax.axhline(battery.recharge_to, color="black", ls=":", lw=0.8)
        for a, b, _ in spans.get(robot, []):
            ax.axvspan(a, b, color=colour[robot], alpha=0.2, lw=0)
        if robot in flat:
            ax.plot(flat[robot], 0.0, marker="x", color="red", ms=10, mew=2)
        ax.set_ylim(-0.05, 1.05)
        ax.set_ylabel(robot, rotation=0, ha="right", va="center")
        ax.grid(alpha=0.3)
    occupancy = axes[-1, 0]
    for charger in chargers:
        changes: list[tuple[float, int]] = []
        for robot_spans in spans.values():
            changes += [(a, 1) for a, b, c in robot_spans if c == charger.id]
            changes += [(b, -1) for a, b, c in robot_spans if c == charger.id]
        times, counts, n = [0.0], [0], 0
        for t, d in sorted(changes):
            n += d
            times.append(t)
            counts.append(n)
        times.append(max(float(run.summary.get("sim_time") or 0.0), times[-1]))
        counts.append(n)
        line: Any = occupancy.step(times, counts, where="post", label=f"{charger.id}")
        occupancy.axhline(charger.slots, color=line[0].get_color(), ls="--", lw=0.6)
    occupancy.set_ylabel("charging", rotation=0, ha="right", va="center")
    occupancy.set_ylim(-0.2, max((c.slots for c in chargers), default=1) + 0.5)
    occupancy.legend(loc="upper left", bbox_to_anchor=(1.0, 1.0), fontsize="small")
    occupancy.set_xlabel(
        "simulated time (s)   — charge   -- reserve   ·· recharge_to   shaded: on a charger"
    )
    axes[0, 0].set_title(
        f"{run.mission.id}: state of charge, and robots on each charger (slots --)"
    )
    fig.tight_layout()
    return _save(fig, path)


def battery_table(run: Run) -> tuple[str, list[str], list[list[str]]] | None:
    """The summary's battery keys per robot with a battery: (caption, header, rows), or None."""
    rows = [
        [
            r["id"],
            f"{100 * r['min_charge']:.0f}%" if r.get("min_charge") is not None else "-",
            str(r["charges"]),
            f"{r['charging_time']:.1f}",
            "yes" if r["depleted"] else "no",
        ]
        for r in run.summary.get("robots", [])
        if "charges" in r
    ]
    if not rows:
        return None
    return "Batteries", ["robot", "lowest charge", "charges", "charging time (s)", "depleted"], rows
