"""Drivers: the robot node's only way to its body; a third-party driver by entry point."""

import json
import math

import pytest
from conftest import Launch, plugin_env, summary

from cams.config.mission import load_mission
from cams.config.schema import ValidationError
from cams.driver import Driver, UnknownDriver, load_driver
from cams.drivers.sim import SimDriver

GOAL = (6.0, 2.0, 0.0)

#: A third-party driver: its own noiseless unicycle, stepped by the lockstep, logging
#: every command it is given and how it was closed.
CART = """
import json, math
from dataclasses import dataclass

from cams.driver import Driver, Odometry, Stamped, spec


@dataclass(frozen=True, kw_only=True)
class CartParams:
    log: str = spec(doc="where to write what the cart was told")
    gain: float = spec(1.0, min=0.5, max=2.0)


class Cart(Driver):
    Params = CartParams
    steppable = True

    def setup(self, robot):
        super().setup(robot)
        self.x, self.y, self.th = robot.start
        self.v = self.omega = self.distance = 0.0
        self.t = 0.0
        self.commands, self.moving = 0, 0

    def command(self, v, omega):
        self.v, self.omega = self.params.gain * v, self.params.gain * omega
        self.commands += 1
        self.moving += abs(v) > 1e-6

    def pose(self):
        return Stamped((self.x, self.y, self.th), self.t)

    def odometry(self):
        return Odometry(self.v, self.omega, self.distance, 0.0)

    def advance(self, dt):
        self.x += self.v * dt * math.cos(self.th)
        self.y += self.v * dt * math.sin(self.th)
        self.th += self.omega * dt
        self.distance += abs(self.v) * dt
        self.t += dt

    def close(self):
        super().close()
        with open(self.params.log, "w") as f:
            json.dump({"commands": self.commands, "moving": self.moving,
                       "last": [self.v, self.omega], "pose": [self.x, self.y, self.th],
                       "distance": self.distance}, f)
"""


def mission_text(driver: str = "", clock: str = "lockstep", speed: float = 1000.0) -> str:
    return f"""
[mission]
id = "cart"
time_limit = 60.0
speed = {speed}
tick = 0.1
clock = "{clock}"

[terrain]
generator = "flat"
size = [16, 16]
resolution = 0.5

[[robots]]
id = "c1"
model = "atrv-mini"
start = [1.0, 2.0, 0.0]
behaviors = ["path_planner"]
{driver}

[[tasks]]
id = "go"
behavior = "path_planner"
goal = [{GOAL[0]}, {GOAL[1]}, {GOAL[2]}]
"""


def problems(tmp_path, text: str) -> list[str]:
    path = tmp_path / "m.toml"
    path.write_text(text)
    with pytest.raises(ValidationError) as err:
        load_mission(path)
    return err.value.problems


def test_sim_is_the_default_and_the_stock_drivers_are_registered(tmp_path):
    path = tmp_path / "m.toml"
    path.write_text(mission_text())
    robot = load_mission(path).robots[0]
    assert robot.driver.name == "sim"
    assert load_driver("sim") is SimDriver and load_driver("sim").steppable
    assert issubclass(load_driver("ros2"), Driver) and not load_driver("ros2").steppable
    with pytest.raises(UnknownDriver, match="'tractor'.*installed: .*ros2, sim"):
        load_driver("tractor")


@pytest.mark.parametrize(
    ("driver", "clock", "speed", "where", "says"),
    [
        ('driver = "tractor"', "lockstep", 1000.0, "robots[0].driver", "unknown driver 'tractor'"),
        ("driver = 3", "lockstep", 1000.0, "robots[0].driver", "expected"),
        ('driver = "ros2"', "lockstep", 1.0, "robots[0].driver", 'clock = "wall"'),
        ('driver = "ros2"', "wall", 5.0, "robots[0].driver", "speed = 1"),
        (
            '[robots.driver]\nname = "ros2"\ndistro = "iron"',
            "wall",
            1.0,
            "robots[0].driver.distro",
            "expected one of humble, jazzy, kilted, rolling",
        ),
        (
            '[robots.driver]\nname = "ros2"\nodom_timeout = -1',
            "wall",
            1.0,
            "robots[0].driver.odom_timeout",
            "",
        ),
        (
            '[robots.driver]\nname = "sim"\nwheels = 4',
            "lockstep",
            1000.0,
            "robots[0].driver.wheels",
            "unknown key",
        ),
    ],
)
def test_a_bad_driver_is_refused_where_it_is_written(tmp_path, driver, clock, speed, where, says):
    found = problems(tmp_path, mission_text(driver, clock, speed))
    assert [p for p in found if f": {where}: " in p and says in p], found


def test_ros2_parameters_are_typed(tmp_path):
    path = tmp_path / "m.toml"
    table = '[robots.driver]\nname = "ros2"\ndistro = "humble"\nnamespace = "/atrv"\ndomain = 7'
    path.write_text(mission_text(table, "wall", 1.0))
    driver = load_mission(path).robots[0].driver
    assert (driver.name, driver.params.distro, driver.params.namespace) == (
        "ros2",
        "humble",
        "/atrv",
    )
    assert (driver.params.domain, driver.params.odom_timeout) == (7, 0.5)


@pytest.mark.slow
def test_a_third_party_driver_installed_by_entry_point_drives_a_mission(tmp_path, plugin_path):
    log = tmp_path / "cart.json"
    env = plugin_env(
        tmp_path,
        "cams_test_cart",
        CART,
        {"cart": "cams_test_cart:Cart"},
        plugin_path,
        "cams.drivers",
    )
    mission = tmp_path / "cart.toml"
    mission.write_text(mission_text(f'[robots.driver]\nname = "cart"\nlog = "{log}"\ngain = 1.0'))
    out = tmp_path / "run"
    run = Launch(mission, out, "--speed", "max", "--quiet", env=env)
    assert run.wait() == 0, run.output
    told = json.loads(log.read_text())
    assert told["commands"] > 50 and told["moving"] > 20  # it drove the cart, one command a step
    assert told["last"] == [0.0, 0.0]  # closed at rest: the node's zero first
    assert math.dist(told["pose"][:2], GOAL[:2]) < 0.2  # PP brought the cart to the goal
    s = summary(out)
    assert s["result"] == "succeeded"
    c1 = next(r for r in s["robots"] if r["id"] == "c1")
    assert c1["distance"] == pytest.approx(told["distance"], rel=0.05)  # its odometry, reported
