"""The mission report: figures and tables of one recorded run, in ``RUN_DIR/report/``.

Everything comes from the run directory that :mod:`cams.net.record` writes
(``meta.json``, ``bus.msgpack``, ``summary.json``) and the mission file named in
``meta.json``. A run whose processes crashed has a torn log and no summary; the
report is then built from what was recorded, with the summary rebuilt by mission
control's own ledger and marked incomplete (:mod:`cams.tools.run`).


Figures are drawn by :mod:`cams.tools.figures` and the modules it names. Tables:
the longest trajectory in the paper's Table I format, and the summary. A fleet
(more than :data:`~cams.tools.figures.FLEET` robots) gets one motivation view
of the whole fleet, and a page per robot (``robot-<id>.html``: its summary row,
the tasks it held, its motivation and tracking figure) linked from the index.
"""

from __future__ import annotations

import html
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")  # files only, never a window

from cams.motion.segments import wrap_angle  # noqa: E402
from cams.motion.trajectory import Trajectory, TrajectoryError  # noqa: E402
from cams.net.messages import Plan  # noqa: E402
from cams.runtime.contact import contacts_of  # noqa: E402
from cams.tools.charge import battery_table, plot_charge
from cams.tools.figures import holder_intervals, is_fleet, plot_motivations, plot_timeline
from cams.tools.fleet_view import plot_fleet_view
from cams.tools.robot_figure import RobotFigures
from cams.tools.run import Run, load_run, plan_trajectory
from cams.tools.terrain_map import plot_terrain

REPORT = "report"
SEGMENT_TYPES = {0: "line", 1: "arc", 2: "clothoid"}


def trajectory_table(run: Run) -> tuple[str, list[str], list[list[str]]]:
    """The longest planned trajectory in the paper's Table I format: (caption, header, rows)."""
    best: tuple[float, str, Plan, Trajectory] | None = None
    for robot, plans in run.plans.items():
        for p in plans:
            try:
                tr = plan_trajectory(p)
            except (TrajectoryError, KeyError, TypeError):
                continue
            if best is None or tr.length > best[0]:
                best = (tr.length, robot, p, tr)
    header = [
        "segment",
        "type",
        "parameters",
        "ending waypoint (x, y, θ)",
        "velocity (v, ω)",
        "t (s)",
    ]
    if best is None:
        return "No trajectory was recorded.", header, []
    length, robot, plan, tr = best
    rows = []
    for r in tr.table:
        rows.append(
            [
                str(r.seg),
                f"{r.type} ({SEGMENT_TYPES.get(r.type, '?')}, {r.kind})",
                ", ".join(f"{v:.4g}" for v in r.params),
                f"({r.x:.3f}, {r.y:.3f}, {wrap_angle(r.theta):.3f})",
                f"({r.v:.3f}, {r.omega:.3f})",
                f"{r.t:.2f}",
            ]
        )
    caption = (
        f"Trajectory of {robot} for task {plan.task or '-'} planned at t={plan.t:.1f} s: "
        f"{length:.2f} m, {tr.duration:.1f} s. Types 0 = line (params dx, dy), "
        f"1 = arc (centre x, y, radius, sweep; radius 0 = point turn), "
        f"2 = clothoid (κ0, σ, length)."
    )
    return caption, header, rows


def _state(task: dict[str, Any]) -> str:
    """A task's end state as the ledger has it, with why (canceled, failed)."""
    state = str(task.get("state") or "-")
    return f"{state} ({task['reason']})" if task.get("reason") else state


def _num(value: Any, fmt: str) -> str:
    return "-" if value is None else format(value, fmt)


def summary_tables(run: Run) -> list[tuple[str, list[str], list[list[str]]]]:
    """Mission, task, robot and contact tables: (caption, header, rows) each."""
    s = run.summary
    mission = [
        ["result", str(s.get("result"))],
        ["simulated time (s)", _num(s.get("sim_time"), ".2f")],
        ["reason", str(run.meta.get("reason", "the run did not finish"))],
        ["recorded messages", str(run.records)],
        ["malformed", str(run.malformed)],
        ["collisions (contacts between robots)", str(s.get("collisions", "-"))],
    ]
    if s.get("messages"):
        m = s["messages"]
        mission.append(
            [
                "bus messages sent / received / dropped",
                f"{m['sent']} / {m['received']} / {m['dropped_malformed']}",
            ]
        )
    tasks = [
        [
            t["id"],
            t["behavior"],
            "yes" if t["done"] else "no",
            f"{100 * t['progress']:.0f}%",
            t["done_by"] or "-",
            _num(t["started"], ".2f"),
            _num(t["finished"], ".2f"),
            " → ".join(t["holders"]) or "-",
            _state(t),
        ]
        for t in s.get("tasks", [])
    ]
    robots = [
        [
            r["id"],
            "yes" if r["alive"] else "no",
            f"{r['distance']:.2f}",
            f"{r['energy']:.1f}",
            str(r["replans"]),
            str(r["takeovers"]),
            _num(r["min_clearance"], ".2f"),
            _num(r.get("min_separation"), ".2f"),
            str(r.get("collisions", "-")),
        ]
        for r in s.get("robots", [])
    ]
    contacts = [
        [f"{c.t:.2f}", f"{c.a} – {c.b}", f"({c.at[0]:.2f}, {c.at[1]:.2f})"]
        + [f"{c.relative_speed:.2f}", f"{c.gap:.3f}"]
        for c in contacts_of(run.events)
    ]
    note = "" if run.complete else " (rebuilt from the recording: the run did not finish)"
    return [
        (f"Mission {s.get('mission')}{note}", ["", ""], mission),
        (
            "Tasks",
            [
                "task",
                "behaviour",
                "done",
                "progress",
                "done by",
                "started (s)",
                "finished (s)",
                "holders",
                "state",
            ],
            tasks,
        ),
        (
            "Robots",
            [
                "robot",
                "alive",
                "distance (m)",
                "energy (J)",
                "replans",
                "takeovers",
                "min clearance (m)",
                "min separation (m)",
                "collisions",
            ],
            robots,
        ),
        (
            "Contacts: bodies that touched (from the recorded collision events)"
            + ("" if contacts else ": none"),
            ["t (s)", "robots", "at (x, y)", "relative speed (m/s)", "gap (m)"],
            contacts,
        ),
    ]


def _html_table(caption: str, header: list[str], rows: list[list[str]]) -> str:
    esc = html.escape
    head = "".join(f"<th>{esc(h)}</th>" for h in header)
    body = "".join("<tr>" + "".join(f"<td>{esc(c)}</td>" for c in row) + "</tr>" for row in rows)
    return f"<table><caption>{esc(caption)}</caption><tr>{head}</tr>{body}</table>"


def _md_table(caption: str, header: list[str], rows: list[list[str]]) -> str:
    def line(cells: list[str]) -> str:
        return "| " + " | ".join(c.replace("|", "\\|") for c in cells) + " |"

    return "\n".join(
        [
            f"**{caption}**",
            "",
            line(header),
            line(["---"] * len(header)),
            *(line(r) for r in rows),
            "",
        ]
    )


# ---------------------------------------------------------------- the report
STYLE = (
    "<style>body{font-family:sans-serif;max-width:1100px;margin:auto}"
    "table{border-collapse:collapse;margin:1em 0}td,th{border:1px solid #999;"
    "padding:2px 6px;font-size:small}caption{font-weight:bold;text-align:left}"
    "img{max-width:100%}</style>"
)


def _html_page(title: str, body: list[str]) -> str:
    return "\n".join(
        [
            "<!doctype html>",
            "<html><head><meta charset='utf-8'>",
            f"<title>{html.escape(title)}</title>",
            f"{STYLE}</head><body>",
            f"<h1>{html.escape(title)}</h1>",
            *body,
            "</body></html>",
            "",
        ]
    )


def _figure_html(caption: str, path: Path) -> str:
    return f"<h2>{html.escape(caption)}</h2><img src='{path.name}' alt='{html.escape(caption)}'>"


def robot_pages(
    run: Run, out: Path, robots_table: tuple[str, list[str], list[list[str]]]
) -> list[Path]:
    """A fleet's page per robot, ``robot-<id>.html`` with ``robot-<id>.png``; their paths."""
    caption, header, rows = robots_table
    spans = holder_intervals(run)
    figures = RobotFigures(run, motivation=True)
    pages = []
    try:
        for r in run.mission.robots:
            image = figures.write(r.id, out / f"robot-{r.id}.png")
            held = sorted((a, b, tid) for tid, s in spans.items() for a, b, who in s if who == r.id)
            tables = [
                (caption, header, [row for row in rows if row[0] == r.id]),
                (
                    "Tasks it held (from its states)" + ("" if held else ": none"),
                    ["task", "from (s)", "to (s)"],
                    [[tid, f"{a:.2f}", f"{b:.2f}"] for a, b, tid in held],
                ),
            ]
            title = f"{r.id}: mission {run.mission.id}, {run.run_dir.name}"
            body = [
                "<p><a href='index.html'>the mission report</a></p>",
                *(_html_table(*t) for t in tables),
                _figure_html(f"Motivation, tracking error and speed of {r.id}", image),
            ]
            page = out / f"robot-{r.id}.html"
            page.write_text(_html_page(title, body))
            pages.append(page)
    finally:
        figures.close()
    return pages


def write_report(run_dir: str | Path, out: str | Path | None = None) -> Path:
    """Write the figures, index.html and report.md of a run; return index.html's path.

    Args:
        run_dir: a run directory of ``cams run`` (or ``cams control --out``).
        out: where to write (default ``RUN_DIR/report``).

    Raises:
        ReportError: the directory holds no readable run.
    """
    run = load_run(run_dir)
    out = Path(out) if out is not None else run.run_dir / REPORT
    out.mkdir(parents=True, exist_ok=True)
    fleet = is_fleet(len(run.mission.robots))
    stops = "stops a replan inserted (×) and replans on the move (◆), contacts (red ×)"
    figures = [
        (
            "The terrain: zones, hidden obstacles, planned paths, driven tracks, "
            + ("robot ids at their final poses, " if fleet else "")
            + stops,
            plot_terrain(run, out / "terrain.png"),
        ),
        (
            "The fleet's activity: each robot's active set over time (its own page has "
            "its motivation lines)",
            plot_fleet_view(run, out / "motivation.png"),
        )
        if fleet
        else (
            "Motivation per robot and behaviour set (dashed: threshold θ)",
            plot_motivations(run, out / "motivation.png"),
        ),
        ("Task holders over time", plot_timeline(run, out / "timeline.png")),
    ]
    if (charge := plot_charge(run, out / "charge.png")) is not None:
        figures.append(("State of charge per robot, and the chargers' occupancy", charge))
    tables = [*summary_tables(run), trajectory_table(run)]
    pages = robot_pages(run, out, tables[2]) if fleet else []
    if not fleet:
        tracking = RobotFigures(run, motivation=False)
        try:
            for r in run.mission.robots:
                path = tracking.write(r.id, out / f"tracking-{r.id}.png")
                figures.append((f"Tracking error and speed of {r.id}", path))
        finally:
            tracking.close()
    if (batteries := battery_table(run)) is not None:
        tables.insert(3, batteries)  # after the robots
    title = f"CAMS report: mission {run.mission.id}, {run.run_dir.name}"
    links = " · ".join(f"<a href='{p.name}'>{html.escape(p.stem[6:])}</a>" for p in pages)
    (out / "index.html").write_text(
        _html_page(
            title,
            [
                *(_html_table(*t) for t in tables),
                *(_figure_html(c, p) for c, p in figures),
                *([f"<h2>A page per robot</h2><p>{links}</p>"] if pages else []),
            ],
        )
    )
    (out / "report.md").write_text(
        "\n".join(
            [
                f"# {title}",
                "",
                *(_md_table(*t) for t in tables),
                *(f"## {c}\n\n![{c}]({p.name})\n" for c, p in figures),
                *(
                    [
                        "## A page per robot\n",
                        " · ".join(f"[{p.stem[6:]}]({p.name})" for p in pages),
                        "",
                    ]
                    if pages
                    else []
                ),
            ]
        )
    )
    return out / "index.html"
