"""A plug-in that brings its own configuration (issue 20): cams-beacon, installed for real.

Its task parameters (channel, power, label) and the radio capability it needs:
every way to get them wrong is named ``FILE: key.path: ...``; given right, the
behaviour in its robot process receives them typed; a robot without the radio
is refused before anything starts.
"""

import os
import shutil
import subprocess
from pathlib import Path

import pytest
from conftest import CAMS, ROOT, summary

from cams import cli
from cams.net import messages
from cams.net.bus import Keys
from cams.net.record import read_recording

PLUGIN = ROOT / "tests" / "plugin"


def _copy(tmp_path: Path, mission_edit=None, robot_edit=None) -> Path:
    """The beacon mission and its robot file under tmp_path, each optionally edited."""
    (tmp_path / "missions").mkdir()
    shutil.copytree(PLUGIN / "robots", tmp_path / "robots")
    robot = tmp_path / "robots" / "radio-rover.toml"
    mission = tmp_path / "missions" / "beacon.toml"
    mission.write_text((mission_edit or str)((PLUGIN / "missions" / "beacon.toml").read_text()))
    robot.write_text((robot_edit or str)(robot.read_text()))
    return mission


def _edit(old, new):
    def apply(text):
        assert old in text, old
        return text.replace(old, new)

    return apply


RADIO = "radio = { range = 40.0 }"
# (case, mission edit, robot edit, file the problem is in, key path, words in the message)
CASES = [
    (
        "unknown parameter",
        _edit("channel = 7", "channel = 7\nchanel = 3"),
        None,
        "beacon.toml",
        "tasks[0].params.chanel",
        ["unknown key", "channel, label, power"],
    ),
    (
        "missing parameter",
        _edit("channel = 7\n", ""),
        None,
        "beacon.toml",
        "tasks[0].params.channel",
        ["missing required key", "an integer"],
    ),
    (
        "mistyped parameter",
        _edit("channel = 7", 'channel = "seven"'),
        None,
        "beacon.toml",
        "tasks[0].params.channel",
        ["expected an integer", "found a string 'seven'"],
    ),
    (
        "parameter out of range",
        _edit("power = 0.25", "power = 1.5"),
        None,
        "beacon.toml",
        "tasks[0].params.power",
        ["expected a value <= 1", "found 1.5"],
    ),
    (
        "parameter against its pattern",
        _edit("power = 0.25", 'power = 0.25\nlabel = "Bad Label"'),
        None,
        "beacon.toml",
        "tasks[0].params.label",
        ["expected a name matching", "'Bad Label'"],
    ),
    (
        "params not a table",
        _edit("[tasks.params]\nchannel = 7\npower = 0.25", "params = 7"),
        None,
        "beacon.toml",
        "tasks[0].params",
        ["expected a table", "found an integer 7"],
    ),
    (
        "parameter written as a task key",
        _edit(
            "work = 3.0\n\n[tasks.params]\nchannel = 7", "work = 3.0\nchannel = 7\n[tasks.params]"
        ),
        None,
        "beacon.toml",
        "tasks[0].channel",
        ["'channel' is a parameter of behaviour 'deploy_beacon'", "params = { channel = ... }"],
    ),
    (
        "location the behaviour does not take",
        _edit("work = 3.0", "work = 3.0\nsite = [4.0, 4.0]"),
        None,
        "beacon.toml",
        "tasks[0].site",
        ["behaviour 'deploy_beacon' takes no 'site'"],
    ),
    (
        "robot without the capability",
        _edit('model = "radio-rover"', 'model = "atrv-mini"'),
        None,
        "beacon.toml",
        "robots[0].behaviors[0]",
        ["robot 'scout1'", "behaviour 'deploy_beacon'", "capability 'radio'", "atrv-mini.toml"],
    ),
    (
        "capability mistyped",
        None,
        _edit(RADIO, 'radio = { range = "far" }'),
        "radio-rover.toml",
        "capabilities.radio.range",
        ["expected a number", "found a string 'far'"],
    ),
    (
        "capability missing a key",
        None,
        _edit(RADIO, "radio = {}"),
        "radio-rover.toml",
        "capabilities.radio.range",
        ["missing required key (a number)"],
    ),
    (
        "capability with an unknown key",
        None,
        _edit(RADIO, "radio = { range = 40.0, rnage = 4.0 }"),
        "radio-rover.toml",
        "capabilities.radio.rnage",
        ["unknown key (expected one of: range)"],
    ),
    (
        "capability out of range",
        None,
        _edit(RADIO, "radio = { range = 0.0 }"),
        "radio-rover.toml",
        "capabilities.radio.range",
        ["expected a value > 0"],
    ),
    (
        "capability not a table",
        None,
        _edit(RADIO, "radio = true"),
        "radio-rover.toml",
        "capabilities.radio",
        ["expected a table, found a boolean True"],
    ),
]


@pytest.mark.parametrize(
    "mission_edit, robot_edit, file, key_path, words",
    [c[1:] for c in CASES],
    ids=[c[0] for c in CASES],
)
def test_every_parameter_and_capability_problem_is_named(
    beacon_plugin, tmp_path, capsys, mission_edit, robot_edit, file, key_path, words
):
    mission = _copy(tmp_path, mission_edit, robot_edit)
    assert cli.main(["validate", str(mission)]) == cli.EXIT_INVALID
    err = capsys.readouterr().err
    hits = [line for line in err.splitlines() if f"{file}: {key_path}: " in line]
    assert hits, err
    for word in words:
        assert any(word in h for h in hits), (word, hits)
    assert "Traceback" not in err


def test_the_beacon_mission_validates_listing_the_plugin(beacon_plugin, capsys):
    assert cli.main(["validate", str(PLUGIN / "missions" / "beacon.toml")]) == cli.EXIT_OK
    assert cli.main(["behaviors"]) == cli.EXIT_OK
    out = capsys.readouterr().out
    assert "deploy_beacon  (cams-beacon 0.1.0, cams_beacon:DeployBeacon)" in out
    assert "channel (an integer, required): radio channel the beacon transmits on" in out
    assert "power (a number, default 0.5): share of full transmit power" in out
    assert "radio = { range }" in out and "haul  (cams " in out


def test_the_behaviour_receives_typed_values_in_its_robot_process(beacon_plugin, tmp_path, launch):
    mission = _copy(tmp_path)
    out = tmp_path / "run"
    run = launch(mission, out, "--quiet")
    assert run.wait() == 0, run.output
    assert summary(out)["result"] == "succeeded"
    keys = Keys("beacon")
    events = [
        messages.decode("event", r.payload)
        for r in read_recording(out)
        if r.key == keys.event("scout1") and r.payload
    ]
    (deployed,) = [e for e in events if e.event == "beacon_deployed"]
    d = deployed.detail
    assert deployed.task == "beacon-1"
    assert (d["params"], d["radio"]) == ("BeaconParams", "Radio")  # the declared dataclasses
    assert d["channel"] == 7 and type(d["channel"]) is int
    assert d["power"] == 0.25 and type(d["power"]) is float
    assert d["label"] == "beacon"  # the declared default
    assert d["range"] == pytest.approx(40.0 * 0.25)  # capability times parameter


def test_cams_run_refuses_a_robot_without_the_capability(beacon_plugin, tmp_path):
    mission = _copy(tmp_path, _edit('model = "radio-rover"', 'model = "atrv-mini"'))
    out = tmp_path / "run"
    done = subprocess.run(
        [*CAMS, "run", str(mission), "--out", str(out), "--quiet"],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=ROOT,
    )
    assert done.returncode == cli.EXIT_INVALID, done.stdout + done.stderr
    assert (
        f"{mission}: robots[0].behaviors[0]: robot 'scout1' (model 'atrv-mini') cannot run "
        "behaviour 'deploy_beacon': it needs capability 'radio'"
    ) in done.stderr
    assert "Traceback" not in done.stderr and not out.exists()  # nothing started


@pytest.fixture
def broken_plugin(tmp_path):
    """Environment for child processes that see an installed plug-in which fails to import."""
    root = tmp_path / "site"
    root.mkdir()
    (root / "cams_broken.py").write_text("raise ImportError('needs libfoo')\n")
    info = root / "cams_broken-0.3.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: cams-broken\nVersion: 0.3\n")
    (info / "entry_points.txt").write_text("[cams.behaviors]\nbroken = cams_broken:Broken\n")
    return {**os.environ, "PYTHONPATH": str(root)}


def test_a_plugin_that_fails_to_import_is_listed_and_breaks_nothing(broken_plugin):
    env = broken_plugin
    listing = subprocess.run(
        [*CAMS, "behaviors"], capture_output=True, text=True, env=env, cwd=ROOT, timeout=120
    )
    assert listing.returncode == 0, listing.stderr
    assert "broken  (cams-broken 0.3, cams_broken:Broken)" in listing.stdout
    assert "cannot be loaded: ImportError: needs libfoo" in listing.stdout
    assert "survey  (cams " in listing.stdout and "haul  (cams " in listing.stdout
    one = subprocess.run(
        [*CAMS, "behaviors", "broken"], capture_output=True, text=True, env=env, cwd=ROOT
    )
    assert one.returncode == cli.EXIT_FAILED and "ImportError: needs libfoo" in one.stdout
    quickstart = subprocess.run(
        [*CAMS, "validate", "missions/quickstart.toml"],
        capture_output=True,
        text=True,
        env=env,
        cwd=ROOT,
    )
    assert quickstart.returncode == 0, quickstart.stderr  # the others still validate


def test_a_task_of_the_broken_plugin_is_a_mission_problem(broken_plugin, tmp_path):
    text = (PLUGIN / "missions" / "beacon.toml").read_text()
    text = text.replace('"deploy_beacon"', '"broken"').replace('"radio-rover"', '"atrv-mini"')
    text = text.replace("[tasks.params]\nchannel = 7\npower = 0.25\n", "")
    mission = tmp_path / "m.toml"
    mission.write_text(text)
    done = subprocess.run(
        [*CAMS, "validate", str(mission)],
        capture_output=True,
        text=True,
        env=broken_plugin,
        cwd=ROOT,
    )
    assert done.returncode == cli.EXIT_INVALID
    assert (
        f"{mission}: tasks[0].behavior: behaviour 'broken' cannot be loaded: "
        "ImportError: needs libfoo"
    ) in done.stderr
