"""``cams new-behavior``: write a complete behaviour plug-in package to start from.

The package installs with ``pip install ./DIR`` (a path: a bare name would ask
the package index) and registers its behaviour in the ``cams.behaviors``
entry-point group. The behaviour shows the stable API (:mod:`cams.behavior`): it
drives to its task's site with PP legs, works there for a time set by its one
parameter (``depth``), and needs one capability (a tool of the behaviour's name,
with ``max_depth``) whose ``check`` refuses a task deeper than any capable robot
reaches. Its robot file declares that capability. Its tests run it on a real
simulated body without zenoh (:mod:`cams.testing`), check the refusal, and run
its one-robot mission with ``cams run``. Everything it needs is in the files
written here, so it passes as written.
"""

from __future__ import annotations

import re
from pathlib import Path

from cams.config.robot_model import available_models

#: Behaviour names: entry-point names and Python identifiers both.
NAME = r"[a-z][a-z0-9_]*"

PYPROJECT = """\
[build-system]
requires = ["setuptools>=61"]
build-backend = "setuptools.build_meta"

[project]
name = "__DIST__"
version = "0.1.0"
description = "CAMS behaviour plug-in: __NAME__"
requires-python = ">=3.11"
dependencies = ["cams"]

[project.optional-dependencies]
test = ["pytest>=8.0"]

# CAMS finds behaviours through this entry-point group; missions name them by the key.
[project.entry-points."cams.behaviors"]
__NAME__ = "__PACKAGE__:__CLS__"

[tool.setuptools]
packages = ["__PACKAGE__"]
"""

BEHAVIOR = '''\
"""The ``__NAME__`` behaviour: drive to the task's site, then work ``depth`` metres down.

Built on the stable API only (``cams.behavior``): PP legs to the site, a
parameter, a capability with a validation ``check``, an estimate for ALLIANCE.
"""

from dataclasses import dataclass
from typing import ClassVar

from cams.behavior import (
    Behavior,
    Pose,
    RobotModel,
    Status,
    StepResult,
    TaskSpec,
    spec,
    travel_time,
)

RATE = 0.5  # m worked per second once at the site


@dataclass(frozen=True, kw_only=True)
class __CLS__Params:
    """The parameters of a ``__NAME__`` task, given under ``[tasks.params]``."""

    depth: float = spec(1.0, min=0.0, min_exclusive=True, doc="m to work down at the site")


@dataclass(frozen=True, kw_only=True)
class __CLS__Tool:
    """The ``__NAME__`` capability: the robot's tool (robot file ``[capabilities]``)."""

    max_depth: float = spec(min=0.0, min_exclusive=True, doc="m the tool reaches")


class __CLS__(Behavior):
    """Drive to ``site``, then work ``depth`` m at RATE m/s; progress is the share worked."""

    name: ClassVar[str] = "__NAME__"
    requires: ClassVar[tuple[str, ...]] = ("site",)
    Params: ClassVar[type] = __CLS__Params
    capabilities: ClassVar[dict[str, type]] = {"__NAME__": __CLS__Tool}

    def check(self, task, robots):
        """Refuse a task deeper than every capable robot's tool reaches (before the run)."""
        reach: dict[float, list[str]] = {}
        for robot in robots:
            reach.setdefault(robot.capability("__NAME__").max_depth, []).append(robot.id)
        if not reach or task.params.depth <= max(reach):
            return []
        ranked = sorted(reach.items(), reverse=True)
        listed = "; ".join(f"{depth:g} m: {', '.join(ids)}" for depth, ids in ranked)
        deeper = f"{task.params.depth:g} m is deeper than any capable robot's __NAME__"
        return [("params.depth", f"{deeper} (max_depth {listed})")]

    def applicable(self, task: TaskSpec) -> bool:
        """Not done, dependencies done, and its site not found out of this robot's reach."""
        return not self.unreachable and super().applicable(task)

    def start(self, task: TaskSpec, progress: float) -> None:
        """Head for the site; the work starts on arrival."""
        super().start(task, progress)
        self.working = False

    def estimate(self, task: TaskSpec, pose: Pose, model: RobotModel) -> float:
        """The planned drive to the site, then the depth not yet worked."""
        left = task.params.depth * (1.0 - self.robot.task_progress(task.id))
        return travel_time(self.robot, model, pose, task.site) + left / RATE

    def step(self, dt: float) -> StepResult:
        """Drive to the site (a PP leg), then work standing still."""
        if not self.working:
            if self.leg is None and not self.go_to(self.task.site):
                return StepResult(Status.FAILURE, self.progress)  # no path: told as an event
            self.working = self.follow(dt)
            if self.unreachable:  # PP missed the site
                return StepResult(Status.FAILURE, self.progress)
            if not self.working:
                return StepResult(Status.RUNNING, self.progress)
        self.robot.drive(0.0, 0.0)
        self.progress = min(1.0, self.progress + RATE * dt / self.params.depth)
        if self.progress >= 1.0 - 1e-9:  # a whole number of steps sums with rounding
            self.progress = 1.0
            self.robot.emit("__NAME___done", depth=self.params.depth)
            return StepResult(Status.SUCCESS, 1.0)
        return StepResult(Status.RUNNING, self.progress)

    def stop(self, reason: str = "done") -> None:
        """Give the leg up (PP ramps down) and stand; ``reason`` says why (done, preempted ...)."""
        self.stop_leg()
        super().stop(reason)
'''

MISSION = """\
# One robot does one __NAME__ task on flat ground: the plug-in's end-to-end check.
# Its model, __SLUG__-rover, is ../robots/__SLUG__-rover.toml: it has the __NAME__ tool.
[mission]
id = "__SLUG__-demo"
seed = 1
time_limit = 120.0
speed = 200.0

[terrain]
generator = "flat"
size = [32, 32]
resolution = 0.5

[[robots]]
id = "r1"
model = "__SLUG__-rover"
start = [2.0, 2.0, 0.0]
behaviors = ["__NAME__"]

[[tasks]]
id = "__SLUG__-1"
behavior = "__NAME__"
site = [10.0, 6.0]

[tasks.params]
depth = 2.0
"""

TEST = '''\
"""Tests of the ``__NAME__`` plug-in: on a simulated body, refused when too deep, end to end."""

import json
import math
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from cams.behavior import Status
from cams.config.mission import load_mission
from cams.config.schema import ValidationError
from cams.testing import SimRobot, run_task

HERE = Path(__file__).resolve().parents[1]
MISSION = HERE / "missions" / "__NAME__.toml"


def test_it_drives_to_its_site_and_works_there():
    mission = load_mission(MISSION)  # validates the params and the capability it declares
    robot = SimRobot(mission, "r1")  # the real planner and body, no zenoh
    outcome = run_task(robot, "__SLUG__-1")
    assert outcome.status is Status.SUCCESS and outcome.reason == "done"
    site = mission.tasks[0].site
    assert math.dist(robot.body.pose[:2], site) < 0.5  # the true pose: at its site
    kinds = [kind for kind, _ in robot.events]
    assert kinds == ["leg_planned", "arrived", "__NAME___done"]
    # the work, 2 m at 0.5 m/s, took 4 s after the drive
    arrived = next(fields["t"] for kind, fields in robot.events if kind == "arrived")
    assert outcome.t - arrived == pytest.approx(4.0, abs=0.1)


def test_a_task_deeper_than_any_tool_reaches_is_refused(tmp_path):
    shutil.copytree(HERE / "robots", tmp_path / "robots")  # the rover, beside the mission
    (tmp_path / "missions").mkdir()
    path = tmp_path / "missions" / "deep.toml"
    path.write_text(MISSION.read_text().replace("depth = 2.0", "depth = 5.0"))
    with pytest.raises(ValidationError) as err:
        load_mission(path)
    assert err.value.problems == [
        f"{path}: tasks[0].params.depth: 5 m is deeper than any capable robot's __NAME__ "
        "(max_depth 3 m: r1)"
    ]


def test_runs_in_a_one_robot_mission(tmp_path):
    out = tmp_path / "run"
    done = subprocess.run(
        [sys.executable, "-m", "cams.cli", "run", str(MISSION), "--out", str(out), "--quiet"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stdout + done.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["result"] == "succeeded"
    assert [t["done_by"] for t in summary["tasks"]] == ["r1"]
'''

README = """\
# __DIST__

A CAMS behaviour plug-in: `__NAME__`. It drives to its task's site with the
robot's PP, then works `depth` metres down with the robot's `__NAME__` tool.

    pip install ./__DIST__            # from the directory above; registers `__NAME__`
    cams behaviors __NAME__           # what it takes: its parameter and capability
    cams run __DIST__/missions/__NAME__.toml
    pip install './__DIST__[test]' && (cd __DIST__ && pytest)

A mission uses it by name; its parameter goes under the task's `params`, and the
robot's model must carry the tool (`robots/__SLUG__-rover.toml` does):

    [[robots]]
    model = "__SLUG__-rover"
    behaviors = ["__NAME__"]

    [[tasks]]
    id = "__SLUG__-1"
    behavior = "__NAME__"
    site = [10.0, 6.0]

    [tasks.params]
    depth = 2.0    # m to work down (> 0, default 1)

    # robots/__SLUG__-rover.toml
    [capabilities]
    __NAME__ = { max_depth = 3.0 }   # m the tool reaches

The behaviour lives in `__PACKAGE__/__init__.py`: `__CLS__Params` declares the
parameter, `__CLS__Tool` the capability, `check` refuses a task deeper than any
capable robot reaches (`cams validate` says so before the run), and `step`
drives and works with the stable API of `cams.behavior`. Its tests use
`cams.testing` (the real planner and body, no zenoh) and `cams run`. See the
CAMS plug-in guide, docs/plugins.md.
"""


class ScaffoldError(ValueError):
    """A name or directory the scaffold cannot use."""


def write_plugin(name: str, directory: Path | None = None) -> Path:
    """Write the plug-in package for behaviour ``name``; return its directory."""
    if not re.fullmatch(NAME, name):
        raise ScaffoldError(
            f"behaviour name: expected a lowercase identifier matching {NAME}, found {name!r}"
        )
    slug = name.replace("_", "-")
    fields = {
        "__NAME__": name,
        "__SLUG__": slug,
        "__DIST__": f"cams-{slug}",
        "__PACKAGE__": f"cams_{name}",
        "__CLS__": "".join(part.capitalize() for part in name.split("_")),
    }
    root = Path(directory) if directory is not None else Path(f"cams-{slug}")
    if root.exists() and (not root.is_dir() or any(root.iterdir())):
        raise ScaffoldError(f"{root}: expected a new or empty directory, found one in use")
    files = {
        "pyproject.toml": PYPROJECT,
        f"{fields['__PACKAGE__']}/__init__.py": BEHAVIOR,
        f"missions/{name}.toml": MISSION,
        f"robots/{slug}-rover.toml": rover(),
        f"tests/test_{name}.py": TEST,
        "README.md": README,
    }
    for rel, template in files.items():
        path = root / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        text = template
        for token, value in fields.items():
            text = text.replace(token, value)
        path.write_text(text)
    return root


def pip_target(root: Path) -> str:
    """``root`` as ``pip install`` takes a directory: a path, never a bare name.

    ``pip install cams-drill`` would ask the package index for a package of that
    name (and install whatever is published there); ``./cams-drill`` is the directory.
    """
    text = str(root)
    return text if root.is_absolute() or text.startswith(("./", "../")) else f"./{text}"


def rover() -> str:
    """The robot file of the plug-in's mission: the shipped atrv-mini, carrying the tool."""
    text = available_models()["atrv-mini"].read_text()
    text = text.replace('name = "atrv-mini"', 'name = "__SLUG__-rover"', 1)
    head = "# The shipped atrv-mini with the __NAME__ tool: the robot the plug-in's mission uses.\n"
    tool = "\n[capabilities]\n__NAME__ = { max_depth = 3.0 }   # m the tool reaches\n"
    return head + text.rstrip("\n") + "\n" + tool
