"""Mission-file validation: every rule, fed a broken file, names the offending key path."""

from pathlib import Path

import numpy as np
import pytest

from cams.config.mission import load_mission
from cams.config.schema import ValidationError

REPO = Path(__file__).resolve().parents[1]

BASE = """
[mission]
id = "t1"
seed = 3

[terrain]
generator = "flat"
size = [40, 60]
resolution = 0.5

[[prohibited]]
id = "mines"
shape = "circle"
center = [10.0, 10.0]
radius = 2.0

[planner]
alpha1 = 1.0

[alliance]
theta = 5.0

[[robots]]
id = "r1"
model = "atrv-mini"
start = [1.0, 1.0, 0.0]
behaviors = ["survey", "excavate"]

[[robots]]
id = "r2"
model = "hauler"
start = [2.0, 1.0, 0.0]
behaviors = ["haul"]

[[tasks]]
id = "look"
behavior = "survey"
params = { points = [[5.0, 5.0], [20.0, 15.0]] }

[[tasks]]
id = "dig"
behavior = "excavate"
site = [25.0, 15.0]
work = 10.0
depends_on = ["look"]

[[tasks]]
id = "carry"
behavior = "haul"
site = [25.0, 15.0]

[tasks.params]
source = "dig"
dump = [2.0, 15.0]
"""


def write(tmp_path: Path, text: str, name: str = "m.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def problems_of(tmp_path: Path, text: str) -> list[str]:
    with pytest.raises(ValidationError) as err:
        load_mission(write(tmp_path, text))
    return err.value.problems


def assert_problem(problems: list[str], key_path: str, *words: str) -> None:
    hits = [p for p in problems if f": {key_path}: " in p]
    assert hits, f"no problem at {key_path!r} in:\n" + "\n".join(problems)
    for word in words:
        assert any(word in h for h in hits), f"{word!r} not in {hits}"


def test_base_mission_is_valid(tmp_path):
    mission = load_mission(write(tmp_path, BASE))
    assert mission.id == "t1"
    assert [r.id for r in mission.robots] == ["r1", "r2"]
    assert mission.extent == (0.0, 0.0, 29.5, 19.5)
    # defaults fill what the file leaves out
    assert mission.file.mission.tick == 0.1
    assert mission.file.planner.alpha2 == 1.0
    assert mission.alliance["r1"]["survey"].theta == 5.0
    assert mission.alliance["r1"]["survey"].delta_fast == 2.0


def test_message_names_file_and_key_path(tmp_path):
    problems = problems_of(tmp_path, BASE.replace("seed = 3", 'seed = "three"'))
    assert problems == [
        f"{tmp_path / 'm.toml'}: mission.seed: expected an integer, found a string 'three'"
    ]


def test_every_problem_is_reported_at_once(tmp_path):
    text = BASE.replace("seed = 3", "seed = -1").replace("alpha1 = 1.0", "alpha1 = -2.0")
    text = text.replace('model = "hauler"', 'model = "tractor"')
    problems = problems_of(tmp_path, text)
    assert_problem(problems, "mission.seed", ">= 0")
    assert_problem(problems, "planner.alpha1", ">= 0")
    assert_problem(problems, "robots[1].model", "tractor", "atrv-mini", "hauler")


def test_unknown_key(tmp_path):
    problems = problems_of(tmp_path, BASE.replace("[planner]", "[planner]\nbeta = 3"))
    assert_problem(problems, "planner.beta", "unknown key", "alpha1")


def test_unknown_table(tmp_path):
    problems = problems_of(tmp_path, BASE + "\n[weather]\nwind = 3\n")
    assert_problem(problems, "weather", "unknown key")


def test_unknown_key_in_nested_entry(tmp_path):
    text = BASE.replace("radius = 2.0", "radius = 2.0\nradious = 2.0")
    assert_problem(problems_of(tmp_path, text), "prohibited[0].radious", "unknown key")


def test_wrong_types(tmp_path):
    text = BASE.replace("start = [1.0, 1.0, 0.0]", 'start = "home"')
    text = text.replace('behaviors = ["haul"]', 'behaviors = "haul"')
    problems = problems_of(tmp_path, text)
    assert_problem(problems, "robots[0].start", "expected an array", "string")
    assert_problem(problems, "robots[1].behaviors", "expected an array")


def test_wrong_length(tmp_path):
    text = BASE.replace("start = [1.0, 1.0, 0.0]", "start = [1.0, 1.0]")
    assert_problem(problems_of(tmp_path, text), "robots[0].start", "3 values", "found 2")


def test_boolean_is_not_a_number(tmp_path):
    text = BASE.replace("alpha1 = 1.0", "alpha1 = true")
    assert_problem(problems_of(tmp_path, text), "planner.alpha1", "number", "boolean")


@pytest.mark.parametrize(
    ("old", "new", "key_path", "expected"),
    [
        ("resolution = 0.5", "resolution = 0.0", "terrain.resolution", ">= 1e-06"),
        ("resolution = 0.5", "resolution = -1.0", "terrain.resolution", ">= 1e-06"),
        ("alpha1 = 1.0", "alpha1 = -0.1", "planner.alpha1", ">= 0"),
        ("alpha1 = 1.0", "alpha1 = 1.0\nepsilon = -1.0", "planner.epsilon", ">= 0"),
        ("alpha1 = 1.0", "alpha1 = 1.0\ntau = -0.5", "planner.tau", ">= 0"),
        ("alpha1 = 1.0", "alpha1 = 1.0\ndelta = -0.5", "planner.delta", ">= 0"),
        ("seed = 3", "seed = 3\nspeed = -5.0", "mission.speed", "> 0"),
        ("seed = 3", "seed = 3\ntime_limit = 0", "mission.time_limit", "> 0"),
        ("theta = 5.0", "theta = 0.0", "alliance.theta", "> 0"),
        ("theta = 5.0", "theta = 5.0\nlambda = -3.0", "alliance.lambda", "> 0"),
        ("radius = 2.0", "radius = -2.0", "prohibited[0].radius", "> 0"),
        ("work = 10.0", "work = -10.0", "tasks[1].work", ">= 0"),
    ],
)
def test_out_of_range_numbers(tmp_path, old, new, key_path, expected):
    assert old in BASE
    assert_problem(problems_of(tmp_path, BASE.replace(old, new, 1)), key_path, expected)


def test_invalid_id_for_key_expression(tmp_path):
    text = BASE.replace('id = "r1"', 'id = "r 1/x"')
    assert_problem(problems_of(tmp_path, text), "robots[0].id", "matching")


def test_duplicate_robot_id(tmp_path):
    text = BASE.replace('id = "r2"', 'id = "r1"')
    assert_problem(problems_of(tmp_path, text), "robots[1].id", "duplicate robot id 'r1'")


def test_duplicate_task_id(tmp_path):
    text = BASE.replace('id = "carry"', 'id = "look"')
    assert_problem(problems_of(tmp_path, text), "tasks[2].id", "duplicate task id 'look'")


def test_unknown_robot_model_lists_available(tmp_path):
    text = BASE.replace('model = "hauler"', 'model = "bulldozer"')
    assert_problem(problems_of(tmp_path, text), "robots[1].model", "bulldozer", "atrv-mini")


def test_unknown_behaviour_lists_installed(tmp_path):
    problems = problems_of(tmp_path, BASE.replace('behavior = "survey"', 'behavior = "dance"'))
    assert_problem(problems, "tasks[0].behavior", "dance", "installed:", "survey", "haul")


def test_unknown_behaviour_set_of_robot(tmp_path):
    text = BASE.replace('behaviors = ["haul"]', 'behaviors = ["haul", "teleport"]')
    assert_problem(problems_of(tmp_path, text), "robots[1].behaviors[1]", "teleport", "installed")


def test_task_behaviour_no_robot_offers(tmp_path):
    text = BASE.replace('behaviors = ["haul"]', 'behaviors = ["survey"]')
    assert_problem(problems_of(tmp_path, text), "tasks[2].behavior", "no robot lists")


def test_dependency_cycle(tmp_path):
    text = BASE.replace('behavior = "survey"\n', 'behavior = "survey"\ndepends_on = ["carry"]\n')
    text = text.replace('behavior = "haul"\n', 'behavior = "haul"\ndepends_on = ["dig"]\n')
    problems = problems_of(tmp_path, text)
    assert_problem(problems, "tasks[0].depends_on", "cycle", "look -> carry -> dig -> look")


def test_self_dependency_and_unknown_dependency(tmp_path):
    text = BASE.replace('depends_on = ["look"]', 'depends_on = ["dig", "nope"]')
    problems = problems_of(tmp_path, text)
    assert_problem(problems, "tasks[1].depends_on[0]", "itself")
    assert_problem(problems, "tasks[1].depends_on[1]", "unknown task id 'nope'")


def test_start_pose_outside_terrain(tmp_path):
    text = BASE.replace("start = [2.0, 1.0, 0.0]", "start = [200.0, 1.0, 0.0]")
    assert_problem(problems_of(tmp_path, text), "robots[1].start", "on the terrain", "29.5")


@pytest.mark.parametrize(
    ("old", "new", "key_path"),
    [
        ("site = [25.0, 15.0]\nwork", "site = [25.0, 50.0]\nwork", "tasks[1].site"),
        ("dump = [2.0, 15.0]", "dump = [-2.0, 15.0]", "tasks[2].params.dump"),
        ("[20.0, 15.0]]", "[20.0, 25.0]]", "tasks[0].params.points[1]"),
    ],
)
def test_task_sites_outside_terrain(tmp_path, old, new, key_path):
    assert old in BASE
    assert_problem(problems_of(tmp_path, BASE.replace(old, new)), key_path, "on the terrain")


def test_zone_shape_rules(tmp_path):
    text = BASE.replace("center = [10.0, 10.0]\nradius = 2.0", "points = [[1.0, 1.0]]")
    problems = problems_of(tmp_path, text)
    assert_problem(problems, "prohibited[0]", "circle needs")
    text = BASE.replace('shape = "circle"', 'shape = "polygon"')
    assert_problem(problems_of(tmp_path, text), "prohibited[0].points", "at least 3")


def test_alliance_override_validated(tmp_path):
    text = BASE.replace(
        'behaviors = ["haul"]',
        'behaviors = ["haul"]\n[robots.alliance.haul]\ntheta = -1.0\n'
        "[robots.alliance.survey]\ntheta = 3.0",
    )
    problems = problems_of(tmp_path, text)
    assert_problem(problems, "robots[1].alliance.haul.theta", "> 0")
    assert_problem(problems, "robots[1].alliance.survey", "does not list")


def test_alliance_override_merges_with_defaults(tmp_path):
    text = BASE.replace(
        'behaviors = ["haul"]', 'behaviors = ["haul"]\n[robots.alliance.haul]\nphi = 9.0'
    )
    mission = load_mission(write(tmp_path, text))
    assert mission.alliance["r2"]["haul"].phi == 9.0
    assert mission.alliance["r2"]["haul"].theta == 5.0


def test_terrain_needs_exactly_one_source(tmp_path):
    text = BASE.replace('generator = "flat"', 'generator = "flat"\nfile = "x.npy"')
    assert_problem(problems_of(tmp_path, text), "terrain", "exactly one")
    text = BASE.replace('generator = "flat"', 'generator = "volcano"')
    assert_problem(problems_of(tmp_path, text), "terrain.generator", "mars", "volcano")


def test_terrain_file_checks(tmp_path):
    text = BASE.replace('generator = "flat"\nsize = [40, 60]', 'file = "ground.npy"')
    assert_problem(problems_of(tmp_path, text), "terrain.file", "not found")
    np.save(tmp_path / "ground.npy", np.zeros(10))
    assert_problem(problems_of(tmp_path, text), "terrain.file", "2-D")
    np.save(tmp_path / "ground.npy", np.zeros((40, 60)))
    assert load_mission(write(tmp_path, text)).extent == (0.0, 0.0, 29.5, 19.5)


@pytest.mark.parametrize("suffix", [".npy", ".tif"])
def test_a_terrain_file_name_too_long_for_the_file_system_is_one_problem(tmp_path, suffix):
    name = "x" * 300 + suffix  # more than a file name may be (255 bytes): OSError, not "missing"
    text = BASE.replace('generator = "flat"\nsize = [40, 60]', f'file = "{name}"')
    assert_problem(problems_of(tmp_path, text), "terrain.file", "cannot open", "too long")


@pytest.mark.parametrize("suffix", [".npy", ".npz", ".tif"])
def test_a_terrain_file_that_is_a_directory_is_one_problem(tmp_path, suffix):
    (tmp_path / f"ground{suffix}").mkdir()
    text = BASE.replace('generator = "flat"\nsize = [40, 60]', f'file = "ground{suffix}"')
    assert_problem(problems_of(tmp_path, text), "terrain.file", "not a file")


def test_npz_resolution_comes_from_file(tmp_path):
    np.savez(tmp_path / "ground.npz", elevation=np.zeros((21, 11)), resolution=2.0)
    text = BASE.replace(
        'generator = "flat"\nsize = [40, 60]\nresolution = 0.5', 'file = "ground.npz"'
    ).replace("[25.0, 15.0]", "[15.0, 15.0]")
    assert load_mission(write(tmp_path, text)).extent == (0.0, 0.0, 20.0, 40.0)
    np.savez(tmp_path / "ground.npz", elevation=np.zeros((21, 11)), resolution=-1.0)
    assert_problem(problems_of(tmp_path, text), "terrain.file", "resolution", "metres per cell > 0")


def test_not_toml_and_missing_file(tmp_path):
    problems = problems_of(tmp_path, "[mission\nid=")
    assert "not valid TOML" in problems[0]
    with pytest.raises(ValidationError, match="file not found"):
        load_mission(tmp_path / "nope.toml")


def test_missing_required_keys(tmp_path):
    problems = problems_of(tmp_path, '[mission]\nid = "x"\n')
    assert_problem(problems, "terrain", "missing required key")
    assert_problem(problems, "robots", "missing required key")
    assert_problem(problems, "tasks", "missing required key")


def test_robot_model_search_path(tmp_path, monkeypatch):
    models = tmp_path / "models"
    models.mkdir()
    text = (REPO / "robots" / "atrv-mini.toml").read_text().replace('"atrv-mini"', '"rover"')
    (models / "rover.toml").write_text(text)
    monkeypatch.setenv("CAMS_ROBOT_PATH", str(models))
    mission = load_mission(write(tmp_path, BASE.replace('model = "atrv-mini"', 'model = "rover"')))
    assert mission.model_of("r1").name == "rover"


def test_broken_robot_description_is_reported_through_the_mission(tmp_path, monkeypatch):
    models = tmp_path / "models"
    models.mkdir()
    text = (REPO / "robots" / "atrv-mini.toml").read_text().replace("v_max = 1.0", "v_max = -1.0")
    (models / "rover.toml").write_text(text)
    monkeypatch.setenv("CAMS_ROBOT_PATH", str(models))
    problems = problems_of(tmp_path, BASE.replace('model = "atrv-mini"', 'model = "rover"'))
    assert_problem(problems, "robots[0].model", "limits.v_max", "rover.toml")


@pytest.mark.parametrize("path", sorted((REPO / "missions").glob("*.toml")), ids=lambda p: p.name)
def test_shipped_missions_validate(path):
    mission = load_mission(path)
    assert mission.robots and mission.tasks


def test_site_prep_mission_meets_its_brief():
    mission = load_mission(REPO / "missions" / "mars-site-prep.toml")
    assert len(mission.robots) >= 4
    assert {r.model for r in mission.robots} == {"atrv-mini", "hauler"}
    assert len(mission.tasks) >= 6 and any(t.depends_on for t in mission.tasks)
    assert mission.file.prohibited and mission.file.hidden_obstacles
    assert min(mission.file.terrain.size) >= 512


def test_old_task_keys_say_how_to_write_them_now(tmp_path):
    # before plug-ins owned their parameters, points, dump and source were task keys
    old = BASE.replace("params = { points = [[5.0, 5.0], [20.0, 15.0]] }", "points = [[5.0, 5.0]]")
    old = old.replace('site = [25.0, 15.0]\n\n[tasks.params]\nsource = "dig"', 'source = "dig"')
    old = old.replace('source = "dig"\n', 'source = "dig"\nsite = [25.0, 15.0]\n')
    problems = problems_of(tmp_path, old)
    for where, key, behavior in [
        ("tasks[0].points", "points", "survey"),
        ("tasks[2].source", "source", "haul"),
        ("tasks[2].dump", "dump", "haul"),
    ]:
        assert_problem(
            problems,
            where,
            f"{key!r} is a parameter of behaviour {behavior!r}",
            f"params = {{ {key} = ... }}",
            "[tasks.params]",
        )
    assert len(problems) == 6, problems  # the other three: then missing from params
