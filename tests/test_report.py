"""The mission report, from a real short mission recorded by ``cams run --report``."""

import json
import math
import os
import shutil
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from conftest import SHORT_MISSION, command_pids, our_processes
from matplotlib.image import imread

from cams.cli import main
from cams.config.mission import load_mission
from cams.net.record import LOG, META, SUMMARY, Recorder
from cams.tools import figures, report, robot_figure, terrain_map
from cams.tools import run as recorded

pytestmark = pytest.mark.slow


def figure_sizes(mission):
    """PNG name → (height, width) in pixels, from the report's declared figure sizes."""
    d = figures.DPI
    sizes = {
        "terrain.png": (terrain_map.TERRAIN_SIZE[1] * d, terrain_map.TERRAIN_SIZE[0] * d),
        "motivation.png": (
            figures.MOTIVATION_PANEL * len(mission.robots) * d,
            figures.MOTIVATION_WIDTH * d,
        ),
        "timeline.png": (figures.timeline_height(mission) * d, figures.TIMELINE_WIDTH * d),
    }
    for r in mission.robots:
        size = robot_figure.TRACKING_SIZE
        sizes[f"tracking-{r.id}.png"] = (size[1] * d, size[0] * d)
    return {k: (round(h), round(w)) for k, (h, w) in sizes.items()}


def assert_figures(directory, mission):
    for name, (h, w) in figure_sizes(mission).items():
        path = directory / name
        assert path.is_file(), name
        img = imread(path)[..., :3]
        assert img.shape[:2] == (h, w), name
        assert img.var() > 1e-3, f"{name} is blank"
        colours = np.unique((img.reshape(-1, 3) * 255).astype(np.uint8), axis=0)
        assert len(colours) > 50, f"{name} has only {len(colours)} colours"
        assert f"src='{name}'" in (directory / "index.html").read_text()
        assert f"]({name})" in (directory / "report.md").read_text()


def md_table(text, caption):
    """Rows (lists of cells) of the report.md table with this bold caption."""
    lines = text.split(f"**{caption}**\n\n", 1)[1].split("\n\n", 1)[0].splitlines()
    return [[c.strip() for c in line.strip("|").split(" | ")] for line in lines[2:]]


def test_run_report_writes_every_figure(recorded_run):
    run_dir, printed = recorded_run
    assert "cams report: wrote" in printed
    mission = load_mission(run_dir.parent / "short.toml")
    assert_figures(run_dir / report.REPORT, mission)


def test_report_numbers_equal_summary(recorded_run):
    run_dir, _ = recorded_run
    summary = json.loads((run_dir / SUMMARY).read_text())
    text = (run_dir / report.REPORT / "report.md").read_text()
    mission_rows = dict(md_table(text, "Mission short"))
    assert mission_rows["result"] == summary["result"]
    assert float(mission_rows["simulated time (s)"]) == pytest.approx(summary["sim_time"], abs=5e-3)
    tasks = {row[0]: row for row in md_table(text, "Tasks")}
    assert set(tasks) == {t["id"] for t in summary["tasks"]}
    for t in summary["tasks"]:
        row = tasks[t["id"]]
        assert row[2] == ("yes" if t["done"] else "no")
        assert row[3] == f"{100 * t['progress']:.0f}%"
        assert row[4] == (t["done_by"] or "-")
        for cell, value in ((row[5], t["started"]), (row[6], t["finished"])):
            assert cell == "-" if value is None else float(cell) == pytest.approx(value, abs=5e-3)
        assert row[7] == (" → ".join(t["holders"]) or "-")
        assert row[8] == t["state"] + (f" ({t['reason']})" if t["reason"] else "")
    robots = {row[0]: row for row in md_table(text, "Robots")}
    for r in summary["robots"]:
        row = robots[r["id"]]
        assert row[1] == ("yes" if r["alive"] else "no")
        assert float(row[2]) == pytest.approx(r["distance"], abs=5e-3)
        assert float(row[3]) == pytest.approx(r["energy"], abs=0.05)
        assert (int(row[4]), int(row[5])) == (r["replans"], r["takeovers"])
    assert robots["r2"][1] == "no" and robots["r1"][1] == "yes"  # r2 was killed at 12 s


def test_summary_rebuilt_from_recording_equals_mission_controls(recorded_run):
    """The crash path's numbers: the ledger replayed over the log gives summary.json."""
    run_dir, _ = recorded_run
    summary = json.loads((run_dir / SUMMARY).read_text())
    rebuilt = recorded.rebuilt_summary(recorded.load_run(run_dir))
    assert rebuilt["tasks"] == summary["tasks"]
    for mine, theirs in zip(rebuilt["robots"], summary["robots"], strict=True):
        assert mine == theirs, {k: (mine[k], theirs[k]) for k in mine if mine[k] != theirs[k]}
    assert rebuilt["sim_time"] == pytest.approx(summary["sim_time"], abs=0.11)


def test_trajectory_table_is_the_longest_plan(recorded_run):
    run_dir, _ = recorded_run
    run = recorded.load_run(run_dir)
    caption, header, rows = report.trajectory_table(run)

    def length(plan):  # from the segment parameters: line (dx, dy), arc (.., r, sweep), clothoid
        return sum(
            math.hypot(r["p0"], r["p1"])
            if r["type"] == 0
            else r["p2"] * abs(r["p3"])
            if r["type"] == 1
            else r["p2"]
            for r in plan.table[1:]
        )

    longest = max((p for plans in run.plans.values() for p in plans), key=length)
    assert f"{length(longest):.2f} m, {longest.duration:.1f} s" in caption
    assert len(rows) == len(longest.table)
    assert header[:5] == [
        "segment",
        "type",
        "parameters",
        "ending waypoint (x, y, θ)",
        "velocity (v, ω)",
    ]
    assert [int(r[0]) for r in rows] == list(range(len(rows)))
    assert {r[1][0] for r in rows} <= {"0", "1", "2"}
    assert "<caption>Trajectory of" in (run_dir / report.REPORT / "index.html").read_text()


def test_tracking_error_is_the_error_posture_of_the_true_pose(recorded_run):
    run_dir, _ = recorded_run
    run = recorded.load_run(run_dir)
    states = run.states["r1"]
    trajectories = [recorded.plan_trajectory(p) for p in run.plans["r1"]]
    series = robot_figure.tracking_series(states, trajectories)
    tracked = ~np.isnan(series[:, 1])
    assert tracked.sum() > 100  # r1 drove for most of the mission
    for s, row in zip(states, series, strict=True):
        if np.isnan(row[1]):
            continue
        # the newest plan that had started: a stop or startup keeps its plan's start time
        started = [tr for tr in trajectories if tr.t_start <= s.t]
        ref = [tr for tr in started if tr.t_start == max(t.t_start for t in started)][-1]
        x, y, th, v, _ = ref.sample(s.t)
        # a rotation keeps distances: |(x_e, y_e)| is the distance from pose to reference
        assert math.hypot(row[1], row[2]) == pytest.approx(
            math.hypot(x - s.pose[0], y - s.pose[1]), abs=1e-9
        )
        assert -math.pi < row[3] <= math.pi
        assert row[5] == pytest.approx(v, abs=1e-12)
    assert np.sqrt(np.nanmean(series[tracked, 2] ** 2)) < 0.2  # the law keeps y_e small


def test_truncated_log_without_summary_still_reports(recorded_run, tmp_path):
    run_dir, _ = recorded_run
    crashed = tmp_path / "crashed"
    shutil.copytree(run_dir, crashed, ignore=shutil.ignore_patterns(report.REPORT, SUMMARY))
    meta = json.loads((crashed / META).read_text())
    for key in ("result", "reason", "sim_time"):
        meta.pop(key, None)
    (crashed / META).write_text(json.dumps(meta))
    log = crashed / LOG
    data = log.read_bytes()
    log.write_bytes(data[: len(data) // 2 + 7])  # torn in the middle of a record
    index = report.write_report(crashed)
    assert index.is_file()
    text = (crashed / report.REPORT / "report.md").read_text()
    assert "the run did not finish" in text
    assert "| result | incomplete |" in text
    assert_figures(crashed / report.REPORT, load_mission(run_dir.parent / "short.toml"))
    run = recorded.load_run(crashed)
    assert 0 < run.summary["sim_time"] < json.loads((run_dir / SUMMARY).read_text())["sim_time"]


def test_mission_control_killed_midway_still_reports(tmp_path):
    """A real crash: SIGKILL to mission control while the mission runs."""
    mission = tmp_path / "short.toml"
    mission.write_text(SHORT_MISSION)
    out = tmp_path / "run"
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "cams.cli",
            "run",
            str(mission),
            "--out",
            str(out),
            "--speed",
            "20",
            "--quiet",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and proc.poll() is None:
            log = out / LOG
            if log.is_file() and log.stat().st_size > 20_000:
                break
            time.sleep(0.1)  # polling a file's growth: there is no event to wait on
        controls = command_pids(str(mission), "control")
        assert len(controls) == 1
        os.kill(controls[0], signal.SIGKILL)
        printed, _ = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
            proc.wait(60)
        for pid in our_processes(str(mission)):
            os.kill(pid, signal.SIGKILL)
    assert proc.returncode == 1
    assert "no summary was written" in printed
    assert not (out / SUMMARY).exists()
    assert main(["report", str(out)]) == 0
    text = (out / report.REPORT / "report.md").read_text()
    assert "the run did not finish" in text
    assert_figures(out / report.REPORT, load_mission(mission))


def test_run_that_recorded_nothing_still_reports(tmp_path):
    """Mission control died before any robot joined: empty log, no summary."""
    mission = tmp_path / "short.toml"
    mission.write_text(SHORT_MISSION)
    Recorder(tmp_path / "run", {"mission": "short", "mission_file": str(mission)}).close()
    report.write_report(tmp_path / "run")
    text = (tmp_path / "run" / report.REPORT / "report.md").read_text()
    assert "| result | incomplete |" in text and "No trajectory was recorded." in text
    assert "| r1 | no | 0.00 | 0.0 | 0 | 0 | - |" in text
    for name in figure_sizes(load_mission(mission)):
        assert (tmp_path / "run" / report.REPORT / name).is_file()


def test_report_of_a_directory_that_is_no_run(tmp_path, capsys):
    assert main(["report", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert str(tmp_path) in err and "not a run directory" in err


def test_64_robots_get_64_distinct_colours():
    colours = figures.palette()
    assert len(colours) >= 64
    for i, a in enumerate(colours):
        for b in colours[:i]:
            assert max(abs(x - y) for x, y in zip(a, b, strict=True)) > 0.05


def test_the_timeline_labels_every_lane_with_its_robot(recorded_run, monkeypatch):
    run_dir, _ = recorded_run
    drawn = []
    monkeypatch.setattr(figures, "_save", lambda fig, path: drawn.append(fig) or path)
    run = recorded.load_run(run_dir)
    figures.plot_timeline(run, run_dir / "unused.png")
    labels = {t.get_text().strip() for t in drawn[0].axes[0].texts}
    held = {robot for spans in figures.holder_intervals(run).values() for *_, robot in spans}
    assert held and held <= labels
