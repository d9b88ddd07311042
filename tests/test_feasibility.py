"""Start poses and task points in forbidden space are reported before a mission runs."""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from cams.config.mission import load_mission
from cams.config.schema import ValidationError
from cams.world.feasibility import check_feasible

REPO = Path(__file__).resolve().parents[1]
QUICKSTART = (REPO / "missions" / "quickstart.toml").read_text()


def on_file_terrain(text: str, name: str) -> str:
    """The mission with its [terrain] tables replaced by the grid file ``name``."""
    start, end = text.index("[terrain]"), text.index("[[prohibited]]")
    return text[:start] + f'[terrain]\nfile = "{name}"\n\n' + text[end:]


def mission_with(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "missions" / "m.toml"
    path.parent.mkdir(exist_ok=True)
    path.write_text(text)
    return path


@pytest.mark.parametrize("path", sorted((REPO / "missions").glob("*.toml")), ids=lambda p: p.name)
def test_shipped_missions_are_feasible(path):
    check_feasible(load_mission(path))


def test_start_and_task_point_in_minefield_are_named(tmp_path):
    # the minefield is a 3 m circle at (16, 16); its centre is forbidden for everyone
    text = QUICKSTART.replace("start = [3.0, 6.0, 0.0]", "start = [16.0, 16.0, 0.0]")
    text = text.replace("[24.0, 24.0]", "[16.5, 15.5]")
    with pytest.raises(ValidationError) as err:
        check_feasible(load_mission(mission_with(tmp_path, text)))
    problems = err.value.problems
    assert any(": robots[1].start: " in p and "prohibited zone" in p for p in problems), problems
    assert any(": tasks[0].params.points[1]: " in p and "atrv-mini" in p for p in problems), (
        problems
    )
    assert len(problems) == 2


def test_challenging_terrain_is_named(tmp_path):
    # a 3 m step across the plot at x = 20 m: far beyond any model's max slope
    z = np.zeros((64, 64))
    z[:, 40:] = 3.0
    (tmp_path / "missions").mkdir()
    np.savez(tmp_path / "missions" / "step.npz", elevation=z, resolution=0.5)
    text = on_file_terrain(QUICKSTART, "step.npz")
    text = text.replace("site = [26.0, 4.0]", "site = [20.0, 4.0]", 1)
    with pytest.raises(ValidationError) as err:
        check_feasible(load_mission(mission_with(tmp_path, text)))
    assert any(
        ": tasks[1].site: " in p and "challenging terrain" in p for p in err.value.problems
    ), err.value.problems


def test_cams_validate_exits_2_on_infeasible_mission(tmp_path):
    path = mission_with(
        tmp_path, QUICKSTART.replace("start = [3.0, 6.0, 0.0]", "start = [16.0, 16.0, 0.0]")
    )
    out = subprocess.run(
        [sys.executable, "-m", "cams.cli", "validate", str(path)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert out.returncode == 2
    assert "robots[1].start: lies in forbidden space" in out.stderr
    assert "Traceback" not in out.stderr


def walled_plot(tmp_path: Path) -> str:
    """The quickstart mission on flat ground cut in two by a 3 m cliff band at x = 20 m."""
    z = np.zeros((64, 64))
    z[:, 40:44] = 3.0
    (tmp_path / "missions").mkdir(exist_ok=True)
    np.savez(tmp_path / "missions" / "wall.npz", elevation=z, resolution=0.5)
    return on_file_terrain(QUICKSTART, "wall.npz")


def test_task_nobody_can_reach_is_named(tmp_path):
    # the dig site (26, 4) lies beyond the wall from every robot that can dig
    text = walled_plot(tmp_path).replace("[24.0, 24.0], [26.0, 12.0]", "[14.0, 24.0], [12.0, 12.0]")
    with pytest.raises(ValidationError) as err:
        check_feasible(load_mission(mission_with(tmp_path, text)))
    problems = err.value.problems
    assert any(
        ": tasks[1].site: " in p and "no robot that can do the task can reach it" in p
        for p in problems
    ), problems
    assert any(
        ": robots[0].start: " in p and "walled off" in p and "dig-pit (site)" in p for p in problems
    ), problems


def test_robot_walled_off_from_its_tasks_is_named(tmp_path):
    # scout2 starts beyond the wall; its teammates can still reach everything
    text = walled_plot(tmp_path).replace("[24.0, 24.0], [26.0, 12.0]", "[14.0, 24.0], [12.0, 12.0]")
    text = text.replace("site = [26.0, 4.0]", "site = [14.0, 4.0]", 2)
    text = text.replace("start = [3.0, 6.0, 0.0]", "start = [28.0, 6.0, 0.0]")
    with pytest.raises(ValidationError) as err:
        check_feasible(load_mission(mission_with(tmp_path, text)))
    problems = err.value.problems
    assert [p for p in problems if ": robots[1].start: " in p and "walled off" in p] and all(
        ": robots[1].start: " in p for p in problems
    ), problems


def test_everything_on_the_robots_side_of_the_wall_is_feasible(tmp_path):
    text = walled_plot(tmp_path).replace("[24.0, 24.0], [26.0, 12.0]", "[14.0, 24.0], [12.0, 12.0]")
    text = text.replace("site = [26.0, 4.0]", "site = [14.0, 4.0]", 2)
    check_feasible(load_mission(mission_with(tmp_path, text)))
