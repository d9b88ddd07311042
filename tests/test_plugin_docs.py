"""docs/plugins.md's drill runs as written: its package, module, files, test and messages.

Each example block of the page carries ``<!-- example: KIND -->`` on the line
before it; this test builds the plug-in from them (the ``module`` blocks in
order, the ``pyproject``'s entry point, the ``robot`` and ``mission`` files),
runs the page's ``test`` block against it, and checks that validation says
exactly what the ``refusal``, ``problems`` and ``capability`` blocks show. (The
page's ``sh`` blocks are run by tests/test_docs.py.)
"""

import re
import sys
from pathlib import Path

import pytest
from conftest import ROOT

from cams.config.mission import load_mission
from cams.config.robot_model import available_models
from cams.config.schema import ValidationError

PAGE = ROOT / "docs" / "plugins.md"
EXAMPLE = re.compile(r"<!-- example: (\w+) -->\n```\w*\n(.*?)\n```", re.S)


def _examples() -> dict[str, list[str]]:
    found: dict[str, list[str]] = {}
    for kind, text in EXAMPLE.findall(PAGE.read_text(encoding="utf-8")):
        found.setdefault(kind, []).append(text)
    return found


BLOCKS = _examples()


def test_the_page_has_every_example_this_test_runs():
    assert sorted(BLOCKS) == [
        "capability",
        "mission",
        "module",
        "problems",
        "pyproject",
        "refusal",
        "robot",
        "test",
    ]


@pytest.fixture(scope="module")
def plugin(tmp_path_factory):
    """The page's plug-in, installed-looking from its blocks, on sys.path here."""
    (entry,) = re.findall(r'^(\w+) = "(\w+):(\w+)"', BLOCKS["pyproject"][0], re.M)
    name, module, cls = entry
    root = tmp_path_factory.mktemp("docplugin")
    (root / f"{module}.py").write_text("\n\n\n".join(BLOCKS["module"]) + "\n")
    info = root / f"{module}-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {module}\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text(f"[cams.behaviors]\n{name} = {module}:{cls}\n")
    sys.path.insert(0, str(root))
    yield name
    sys.path.remove(str(root))
    sys.modules.pop(module, None)


def _site(directory: Path, mission: str) -> Path:
    """A site directory: robots/driller.toml (atrv-mini's tables and the page's) and the mission."""
    (directory / "robots").mkdir(parents=True)
    (directory / "missions").mkdir()
    rover = (
        available_models()["atrv-mini"]
        .read_text()
        .replace('name = "atrv-mini"', 'name = "driller"')
    )
    (directory / "robots" / "driller.toml").write_text(rover + "\n" + BLOCKS["robot"][0] + "\n")
    (directory / "missions" / "drill.toml").write_text(mission)
    return directory


def _problems(directory: Path, mission: str, monkeypatch) -> list[str]:
    monkeypatch.chdir(_site(directory, mission))
    with pytest.raises(ValidationError) as err:
        load_mission("missions/drill.toml")
    return list(err.value.problems)


def test_the_pages_test_block_passes(plugin, tmp_path, monkeypatch):
    monkeypatch.chdir(_site(tmp_path, BLOCKS["mission"][0]))
    exec(compile(BLOCKS["test"][0], f"{PAGE}:test", "exec"), {})  # its asserts are the test


def test_a_hole_deeper_than_any_drill_is_refused_as_the_page_says(plugin, tmp_path, monkeypatch):
    mission = BLOCKS["mission"][0]
    assert "params = { depth = 1.5 }" in mission  # core-2's, as the page says
    deep = mission.replace("params = { depth = 1.5 }", "params = { depth = 5.0 }")
    assert _problems(tmp_path, deep, monkeypatch) == BLOCKS["refusal"][0].splitlines()


def test_bad_parameters_are_reported_as_the_page_says(plugin, tmp_path, monkeypatch):
    mission = BLOCKS["mission"][0]
    bad = mission.replace("\ndepth = 2.5", "\ndepht = 2.5").replace(
        'bit = "diamond"', 'bit = "steel"'
    )
    assert bad.count("depht") == 1 and "steel" in bad
    assert _problems(tmp_path, bad, monkeypatch) == BLOCKS["problems"][0].splitlines()


def test_a_robot_without_the_drill_is_refused_as_the_page_says(plugin, tmp_path, monkeypatch):
    lacking = BLOCKS["mission"][0].replace('model = "driller"', 'model = "atrv-mini"', 1)
    models = str(available_models()["atrv-mini"].parent.parent)
    said = [line.replace(models, "…") for line in _problems(tmp_path, lacking, monkeypatch)]
    assert said == BLOCKS["capability"][0].splitlines()
