"""The report at fleet size, from one real fleet-12 run (past FLEET robots) and a 64-robot mission.

Twelve robots are the smallest generated fleet past :data:`cams.tools.figures.FLEET`
and keep the suite's time small; the 64-robot figures are drawn from that mission
with nothing recorded: a row, a lane, a label per robot and per task, as large as
they get, without minutes of running it.
"""

import numpy as np
import pytest
from conftest import Launch
from matplotlib.image import imread

from cams.cli import main
from cams.config.mission import load_mission
from cams.net.record import Recorder
from cams.tools import figures, fleet_view, report, robot_figure, terrain_map
from cams.tools import run as recorded
from cams.tools.fleet import fleet_mission

pytestmark = pytest.mark.slow
ROBOTS = 12


@pytest.fixture(scope="module")
def fleet_run(tmp_path_factory):
    """fleet-12 at ``--speed max``, then ``cams report``: (run directory, its report)."""
    root = tmp_path_factory.mktemp("fleet-report")
    mission = root / f"fleet-{ROBOTS}.toml"
    mission.write_text(fleet_mission(ROBOTS))
    run = Launch(mission, root / "run", "--speed", "max", "--quiet")
    code = run.wait(timeout=600)  # always stops it, and everything it started
    assert code in (0, 1), run.output  # succeeded, or timed out honestly: either reports
    assert main(["report", str(root / "run")]) == 0
    return root / "run", root / "run" / report.REPORT


def pixels(path):
    """(width, height) of a PNG."""
    h, w = imread(path).shape[:2]
    return w, h


def assert_within_budget(directory):
    pngs = sorted(directory.glob("*.png"))
    assert pngs
    for png in pngs:
        w, h = pixels(png)
        assert w <= figures.BUDGET[0] and h <= figures.BUDGET[1], (png.name, w, h)


def drawn(monkeypatch, module, draw, *args):
    """The figure ``draw`` makes, caught before it is saved (and drawn, for its layout)."""
    figs = []
    monkeypatch.setattr(module, "_save", lambda fig, path: figs.append(fig) or path)
    draw(*args)
    figs[0].canvas.draw()
    return figs[0]


def test_fleet_report_has_a_page_per_robot_and_fits_the_budget(fleet_run):
    run_dir, out = fleet_run
    mission = load_mission(next(run_dir.parent.glob("*.toml")))
    assert_within_budget(out)
    d = figures.DPI
    size = terrain_map.FLEET_TERRAIN_SIZE
    assert pixels(out / "terrain.png") == (size[0] * d, size[1] * d)
    w, h = fleet_view.view_size(ROBOTS)
    assert pixels(out / "motivation.png") == (round(w * d), round(h * d))
    index = (out / "index.html").read_text()
    md = (out / "report.md").read_text()
    assert not list(out.glob("tracking-*.png"))  # on the robots' pages instead
    for r in mission.robots:
        page = out / f"robot-{r.id}.html"
        assert f"href='{page.name}'" in index and f"]({page.name})" in md
        text = page.read_text()
        assert f"src='robot-{r.id}.png'" in text and "href='index.html'" in text
        assert f"<td>{r.id}</td>" in text  # its row of the robots table
        assert pixels(out / f"robot-{r.id}.png") == tuple(v * d for v in robot_figure.ROBOT_SIZE)
        img = imread(out / f"robot-{r.id}.png")[..., :3]
        assert img.var() > 1e-3


def test_fleet_map_labels_robots_and_keeps_its_legend_inside(fleet_run, monkeypatch):
    run_dir, _ = fleet_run
    run = recorded.load_run(run_dir)
    fig = drawn(monkeypatch, terrain_map, terrain_map.plot_terrain, run, run_dir / "x.png")
    ax = fig.axes[0]
    legend = ax.get_legend()
    assert legend is not None
    box, frame = legend.get_window_extent(), fig.bbox
    assert frame.x0 <= box.x0 and box.x1 <= frame.x1 and frame.y0 <= box.y0 and box.y1 <= frame.y1
    assert not box.overlaps(ax.get_window_extent())  # nothing of the site under it
    entries = [t.get_text() for t in legend.get_texts()]
    assert len(entries) <= 8
    ids = [r.id for r in run.mission.robots]
    assert not any(rid in e for e in entries for rid in ids)  # no legend entry per robot
    labels = {t.get_text(): t.xy for t in ax.texts if t.get_text() in ids}
    assert set(labels) == set(ids)
    for rid in ids:  # at the final pose
        assert labels[rid] == pytest.approx(tuple(run.states[rid][-1].pose[:2]))


def test_survey_leg_ends_are_not_drawn_as_stops(fleet_run, monkeypatch):
    run_dir, _ = fleet_run
    run = recorded.load_run(run_dir)
    corners = [
        tuple(p) for t in run.mission.tasks if t.behavior == "survey" for p in t.params.points
    ]
    ends = [  # where the surveyors' plans come to rest: each leg's stop rows
        (row.x, row.y)
        for plans in run.plans.values()
        for tr in recorded.plan_trajectories(plans)
        for row in tr.table
        if row.kind == "stop"
    ]
    near = lambda p, q: np.hypot(p[0] - q[0], p[1] - q[1]) < 0.3  # noqa: E731
    assert any(near(c, e) for c in corners for e in ends)  # the old figure drew these
    inserted = [tuple(e.detail["rest"]) for e in run.events if e.event == "stop_inserted"]
    fig = drawn(monkeypatch, terrain_map, terrain_map.plot_terrain, run, run_dir / "x.png")
    marks = [c for c in fig.axes[0].collections if c.get_gid() == "stops"]
    xs = [tuple(p) for c in marks for p in c.get_offsets()]
    rounded = lambda points: {(round(x, 3), round(y, 3)) for x, y in points}  # noqa: E731
    assert rounded(xs) == rounded(inserted)
    for c in corners:
        if not any(near(c, p) for p in inserted):
            assert not any(near(c, p) for p in xs), c


def test_fleet_view_shows_each_task_done_by_its_robot(fleet_run):
    """Oracle: mission control's summary says who finished what, between which times."""
    run_dir, _ = fleet_run
    run = recorded.load_run(run_dir)
    end = float(run.summary["sim_time"])
    times = np.linspace(0.0, end, 801)
    codes, urge, behaviours = fleet_view.activity_cells(run, times)
    rows = {r.id: i for i, r in enumerate(run.mission.robots)}
    assert codes.shape == (ROBOTS, len(times)) and 0.0 <= urge.min() <= urge.max() <= 1.0
    done = [t for t in run.summary["tasks"] if t["done"] and t["done_by"]]
    assert done
    for t in done:
        during = (times > t["started"]) & (times < t["finished"])
        row = codes[rows[t["done_by"]], during]
        assert behaviours.index(t["behavior"]) in row, t["id"]
    idle = codes == fleet_view.IDLE
    assert idle.any() and (urge[~idle] == 0).all()


def test_64_robot_figures_stay_within_the_budget(tmp_path, monkeypatch):
    """The figures whose size grows with the fleet, drawn for 64 robots and 64 tasks.

    A robot's page figure has one size whatever the fleet (checked on fleet-12's).
    """
    mission = tmp_path / "fleet-64.toml"
    mission.write_text(fleet_mission(64))
    Recorder(tmp_path / "run", {"mission": "fleet-64", "mission_file": str(mission)}).close()
    run = recorded.load_run(tmp_path / "run")
    out = tmp_path / "figures"
    out.mkdir()
    fleet_view.plot_fleet_view(run, out / "motivation.png")
    figures.plot_timeline(run, out / "timeline.png")
    terrain_map.plot_terrain(run, out / "terrain.png")
    assert_within_budget(out)
    assert pixels(out / "timeline.png")[1] == round(figures.timeline_height(run.mission) * 100)
    w, h = robot_figure.ROBOT_SIZE
    assert w * figures.DPI <= figures.BUDGET[0] and h * figures.DPI <= figures.BUDGET[1]
    fig = drawn(monkeypatch, terrain_map, terrain_map.plot_terrain, run, tmp_path / "x.png")
    box = fig.axes[0].get_legend().get_window_extent()
    assert fig.bbox.x0 <= box.x0 and box.x1 <= fig.bbox.x1 and fig.bbox.y0 <= box.y0
    assert len(fig.axes[0].get_legend().get_texts()) <= 8
