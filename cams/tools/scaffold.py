"""``cams new-behavior``: write a complete behaviour plug-in package to start from.

The package installs with ``pip install DIR`` and registers its behaviour in the
``cams.behaviors`` entry-point group; its test runs the behaviour without zenoh
and then in a one-robot mission with ``cams run``. Everything it needs is in the
files written here, so it passes as written.
"""

from __future__ import annotations

import re
from pathlib import Path

#: Behaviour names: entry-point names and Python identifiers both.
NAME = r"[a-z][a-z0-9_]*"

PYPROJECT = """\
[build-system]
requires = ["setuptools>=61"]
build-backend = "setuptools.build_meta"

[project]
name = "{dist}"
version = "0.1.0"
description = "CAMS behaviour plug-in: {name}"
requires-python = ">=3.11"
dependencies = ["cams"]

[project.optional-dependencies]
test = ["pytest>=8.0"]

# CAMS finds behaviours through this entry-point group; missions name them by the key.
[project.entry-points."cams.behaviors"]
{name} = "{package}:{cls}"

[tool.setuptools]
packages = ["{package}"]
"""

BEHAVIOR = '''\
"""The ``{name}`` behaviour: stand where the robot is for ``params.duration`` seconds."""

from dataclasses import dataclass
from typing import ClassVar

from cams.behavior import Behavior, Status, StepResult, spec


@dataclass(frozen=True, kw_only=True)
class {cls}Params:
    """The parameters of a ``{name}`` task, given under ``[tasks.params]``."""

    duration: float = spec(5.0, min=0.0, min_exclusive=True, doc="seconds to stand still")


class {cls}(Behavior):
    """Hold still for ``duration`` seconds; progress is the share of that time.

    Replace ``step`` with the real work: read ``self.robot.pose`` and
    ``self.robot.time``, drive with ``self.robot.drive`` (or plan with
    ``self.robot.navigator``), and return the task's progress.
    """

    name: ClassVar[str] = "{name}"
    Params: ClassVar[type] = {cls}Params

    def step(self, dt: float) -> StepResult:
        """Stand, count time, report progress."""
        self.robot.drive(0.0, 0.0)
        self.progress = min(1.0, self.progress + dt / self.params.duration)
        if self.progress >= 1.0 - 1e-9:  # a whole number of steps sums with rounding
            self.progress = 1.0
            self.robot.emit("{name}_done", duration=self.params.duration)
            return StepResult(Status.SUCCESS, 1.0)
        return StepResult(Status.RUNNING, self.progress)
'''

MISSION = """\
# One robot does one {name} task on flat ground: the plug-in's end-to-end check.
[mission]
id = "{slug}-demo"
seed = 1
time_limit = 60.0
speed = 200.0

[terrain]
generator = "flat"
size = [16, 16]
resolution = 0.5

[[robots]]
id = "r1"
model = "atrv-mini"
start = [2.0, 2.0, 0.0]
behaviors = ["{name}"]

[[tasks]]
id = "{slug}-1"
behavior = "{name}"

[tasks.params]
duration = 2.0
"""

TEST = '''\
"""Tests of the ``{name}`` plug-in: unit steps without zenoh, then a real one-robot mission."""

import json
import subprocess
import sys
from pathlib import Path

from cams.behavior import Status, load_behavior
from cams.config.mission import load_mission

MISSION = Path(__file__).resolve().parents[1] / "missions" / "{name}.toml"


class StandingRobot:
    """Just the parts of a RobotHandle this behaviour uses: no zenoh, no body."""

    id = "r1"

    def __init__(self):
        self.wheels, self.events = None, []

    def drive(self, left, right):
        self.wheels = (left, right)

    def task_progress(self, task_id):
        return 0.0

    def emit(self, kind, **fields):
        self.events.append((kind, fields))


def test_steps_without_zenoh():
    mission = load_mission(MISSION)  # validates the params the behaviour declares
    task = mission.tasks[0]
    behavior = load_behavior("{name}")()
    robot = StandingRobot()
    behavior.setup(robot)
    assert behavior.applicable(task)
    behavior.start(task, 0.0)
    results = [behavior.step(0.5) for _ in range(4)]  # duration 2.0 s
    assert [r.status for r in results] == [Status.RUNNING] * 3 + [Status.SUCCESS]
    assert robot.wheels == (0.0, 0.0) and robot.events == [("{name}_done", {{"duration": 2.0}})]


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
# {dist}

A CAMS behaviour plug-in: `{name}`.

    pip install .            # registers `{name}` in the cams.behaviors group
    cams behaviors {name}    # what it takes: its parameters and capabilities
    cams run missions/{name}.toml
    pip install '.[test]' && pytest

A mission uses it by name; its parameters go under the task's `params`:

    [[robots]]
    behaviors = ["{name}"]

    [[tasks]]
    id = "{slug}-1"
    behavior = "{name}"

    [tasks.params]
    duration = 2.0    # seconds to stand still (> 0, default 5)

The behaviour lives in `{package}/__init__.py`: its `Params` dataclass declares
the parameters (type, default, range, doc) and `step` does the work. Add
`capabilities = {{"drill": Drill}}` to require something of the robot (its robot
file then declares `drill = {{ ... }}` under `[capabilities]`). See the CAMS
plug-in guide, docs/plugins.md.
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
        "name": name,
        "slug": slug,
        "dist": f"cams-{slug}",
        "package": f"cams_{name}",
        "cls": "".join(part.capitalize() for part in name.split("_")),
    }
    root = Path(directory) if directory is not None else Path(f"cams-{slug}")
    if root.exists() and (not root.is_dir() or any(root.iterdir())):
        raise ScaffoldError(f"{root}: expected a new or empty directory, found one in use")
    files = {
        "pyproject.toml": PYPROJECT,
        f"{fields['package']}/__init__.py": BEHAVIOR,
        f"missions/{name}.toml": MISSION,
        f"tests/test_{name}.py": TEST,
        "README.md": README,
    }
    for rel, template in files.items():
        path = root / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(template.format(**fields))
    return root
