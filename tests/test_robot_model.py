"""Robot descriptions: the shipped ones load, broken ones name the key path."""

from pathlib import Path

import pytest

from cams.config.robot_model import available_models, load_robot_model
from cams.config.schema import ValidationError

REPO = Path(__file__).resolve().parents[1]
ATRV = (REPO / "robots" / "atrv-mini.toml").read_text()


@pytest.mark.parametrize("path", sorted((REPO / "robots").glob("*.toml")), ids=lambda p: p.name)
def test_shipped_descriptions_load(path):
    model = load_robot_model(path)
    assert model.name == path.stem
    assert model.safety.v_safe <= model.limits.v_max


def test_atrv_mini_is_atrv_like():
    model = load_robot_model(REPO / "robots" / "atrv-mini.toml")
    assert model.geometry.wheel_radius == pytest.approx(0.125)
    assert model.geometry.track_width == pytest.approx(0.5)
    assert model.limits.v_max == pytest.approx(1.0)


def test_hauler_is_heavier_and_slower():
    atrv = load_robot_model(REPO / "robots" / "atrv-mini.toml")
    hauler = load_robot_model(REPO / "robots" / "hauler.toml")
    assert hauler.geometry.mass > atrv.geometry.mass
    assert hauler.limits.v_max < atrv.limits.v_max


def test_shipped_models_are_found_without_a_mission():
    assert {"atrv-mini", "hauler"} <= set(available_models())


def broken(tmp_path, old, new):
    assert old in ATRV
    path = tmp_path / "bot.toml"
    path.write_text(ATRV.replace(old, new))
    with pytest.raises(ValidationError) as err:
        load_robot_model(path)
    return err.value.problems


@pytest.mark.parametrize(
    ("old", "new", "key_path"),
    [
        ("wheel_radius = 0.125", "wheel_radius = 0.0", "geometry.wheel_radius"),
        ("v_max = 1.0", "v_max = -1.0", "limits.v_max"),
        ("efficiency = 0.6", "efficiency = 1.5", "power.efficiency"),
        ("c1 = 0.7", 'c1 = "high"', "tracking.c1"),
        ("[sensor]", "[sensor]\nlidar = true", "sensor.lidar"),
        ("v_safe = 0.3", "v_safe = 3.0", "safety.v_safe"),
        ("mass = 45.0", "", "geometry.mass"),
    ],
)
def test_broken_description_names_key(tmp_path, old, new, key_path):
    problems = broken(tmp_path, old, new)
    assert any(f"bot.toml: {key_path}: " in p for p in problems), problems
