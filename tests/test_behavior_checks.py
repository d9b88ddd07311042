"""A behaviour's ``check(task, robots)``: refusals before the run, beside the file's others."""

import sys
import textwrap

import pytest
from conftest import ROOT

from cams.config.mission import load_mission
from cams.config.schema import ValidationError

CHECKED = """
from dataclasses import dataclass

from cams.behavior import Behavior, spec


@dataclass(frozen=True, kw_only=True)
class BoreParams:
    depth: float = spec(1.0, min=0.0, min_exclusive=True, doc="m to drill")


@dataclass(frozen=True, kw_only=True)
class BoreTool:
    max_depth: float = spec(min=0.0, min_exclusive=True, doc="m the drill reaches")


class Bore(Behavior):
    name = "bore"
    Params = BoreParams
    capabilities = {"bore": BoreTool}

    def check(self, task, robots):
        reach = {}
        for robot in robots:
            reach.setdefault(robot.capability("bore").max_depth, []).append(robot.id)
        if reach and task.params.depth > max(reach):
            ranked = sorted(reach.items(), reverse=True)
            listed = "; ".join(f"{d:g} m: {', '.join(ids)}" for d, ids in ranked)
            deeper = f"{task.params.depth:g} m is deeper than any capable robot's bore"
            return [("params.depth", f"{deeper} (max_depth {listed})")]
        return []


class Raises(Behavior):
    name = "raises"

    def check(self, task, robots):
        raise KeyError("oops")


class Garbled(Behavior):
    name = "garbled"

    def check(self, task, robots):
        return ["not a pair"]
"""


@pytest.fixture(scope="module")
def checked_plugins(tmp_path_factory):
    """The ``bore``, ``raises`` and ``garbled`` behaviours, installed-looking, in this process."""
    root = tmp_path_factory.mktemp("checks")
    (root / "cams_test_checks.py").write_text(textwrap.dedent(CHECKED))
    info = root / "cams_test_checks-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: cams-test-checks\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text(
        "[cams.behaviors]\nbore = cams_test_checks:Bore\nraises = cams_test_checks:Raises\n"
        "garbled = cams_test_checks:Garbled\n"
    )
    sys.path.insert(0, str(root))
    yield root
    sys.path.remove(str(root))
    sys.modules.pop("cams_test_checks", None)


def _site(tmp_path, depths, tasks):
    """A mission directory: robots b1.. with bore max_depth ``depths``, and ``tasks`` TOML."""
    (tmp_path / "robots").mkdir()
    (tmp_path / "missions").mkdir()
    rover = (ROOT / "tests" / "plugin" / "robots" / "radio-rover.toml").read_text()
    for i, depth in enumerate(depths):
        text = rover.replace('name = "radio-rover"', f'name = "borer{i}"')
        (tmp_path / "robots" / f"borer{i}.toml").write_text(
            text.replace("radio = { range = 40.0 }", f"bore = {{ max_depth = {depth} }}")
        )
    robots = "".join(
        f'[[robots]]\nid = "b{i + 1}"\nmodel = "borer{i}"\nstart = [{2 + i}, 2, 0]\n'
        'behaviors = ["bore", "raises", "garbled"]\n'
        for i in range(len(depths))
    )
    path = tmp_path / "missions" / "m.toml"
    path.write_text(
        '[mission]\nid = "bores"\n[terrain]\ngenerator = "flat"\nsize = [16, 16]\n'
        f"resolution = 0.5\n{robots}{tasks}"
    )
    return path


def _problems(path):
    with pytest.raises(ValidationError) as err:
        load_mission(path)
    return [line.split(": ", 1)[1] for line in err.value.problems]


def test_a_check_refuses_what_no_capable_robot_can_do(tmp_path, checked_plugins):
    task = '[[tasks]]\nid = "t{}"\nbehavior = "bore"\nparams = {{ depth = {} }}\n'
    path = _site(tmp_path, [3.0, 3.0, 2.0], task.format(0, 2.5) + task.format(1, 5))
    assert _problems(path) == [
        "tasks[1].params.depth: 5 m is deeper than any capable robot's bore "
        "(max_depth 3 m: b1, b2; 2 m: b3)"
    ]
    path.write_text(path.read_text().replace("depth = 5", "depth = 3"))
    mission = load_mission(path)  # as deep as the deepest reaches: valid
    assert [t.params.depth for t in mission.tasks] == [2.5, 3.0]


def test_a_check_that_raises_or_returns_nonsense_is_a_problem_not_a_traceback(
    tmp_path, checked_plugins
):
    tasks = '[[tasks]]\nid = "a"\nbehavior = "raises"\n[[tasks]]\nid = "b"\nbehavior = "garbled"\n'
    assert _problems(_site(tmp_path, [3.0], tasks)) == [
        "tasks[0].behavior: behaviour 'raises': its check raised KeyError: 'oops'",
        "tasks[1].behavior: behaviour 'garbled': its check returned 'not a pair', expected "
        "(key path, message) pairs",
    ]
