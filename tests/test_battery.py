"""Batteries without a bus: the drain against the energy model's closed form, charging, the
recharge motivation, charger claims, the energy of a task, and validation of every new key."""

import io
import math
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from cams.config.chargers import Charger, slot_points, slot_spacing
from cams.config.mission import load_mission
from cams.config.robot_model import Battery, load_robot_model
from cams.config.schema import ValidationError
from cams.drivers.driver import DriverRobot
from cams.drivers.sim import SimDriver
from cams.net.messages import RobotView, State, View
from cams.runtime.faults import parse_fault
from cams.runtime.ledger import RobotEntry
from cams.runtime.live import LiveView
from cams.team.behavior import Behavior
from cams.team.charging import ChargerBook, RechargeSet, need, recharge_impatience
from cams.team.reach import check_energy
from cams.world.battery import Charge
from cams.world.energy import GRAVITY, RollingEnergy, flat_energy, path_energy
from cams.world.feasibility import check_feasible
from cams.world.sim import Body

REPO = Path(__file__).resolve().parents[1]
ROVER = (REPO / "robots" / "atrv-mini.toml").read_text().replace('"atrv-mini"', '"rover-e"')
BATTERY = """
[battery]
capacity = 8.0
reserve = 0.1
charge_power = 0.3
recharge_to = 0.9
"""
MODEL = load_robot_model(REPO / "robots" / "atrv-mini.toml")
PERFECT = dict(wheel_radius_error=0.0, track_width_error=0.0, wheel_speed_noise=0.0, pose_noise=0.0)
PERFECT["slip"] = 0.0
SPEC = Battery(capacity=8.0, reserve=0.1, charge_power=0.3, recharge_to=0.9)

MISSION = """
[mission]
id = "b"

[terrain]
generator = "flat"
size = [40, 40]
resolution = 0.5

[[chargers]]
id = "dock"
at = [3.0, 3.0]

[[robots]]
id = "r1"
model = "rover-e"
start = [2.0, 2.0, 0.0]
behaviors = ["survey"]

[[tasks]]
id = "look"
behavior = "survey"
params = { points = [[10.0, 10.0]] }
"""


def mission_file(tmp_path: Path, text: str = MISSION, battery: str = BATTERY) -> Path:
    """``text`` as missions/m.toml with robots/rover-e.toml (the ATRV-mini and ``battery``)."""
    (tmp_path / "robots").mkdir(exist_ok=True)
    (tmp_path / "robots" / "rover-e.toml").write_text(ROVER + battery)
    path = tmp_path / "missions" / "m.toml"
    path.parent.mkdir(exist_ok=True)
    path.write_text(text)
    return path


def problems(call, *args) -> list[str]:
    with pytest.raises(ValidationError) as err:
        call(*args)
    return err.value.problems


def problem_at(found: list[str], key_path: str, *words: str) -> str:
    hits = [p for p in found if f": {key_path}: " in p]
    assert hits, f"no problem at {key_path!r} in:\n" + "\n".join(found)
    for word in words:
        assert any(word in h for h in hits), f"{word!r} not in {hits}"
    return hits[0]


# -- the drain and the charge ---------------------------------------------------------------
def drive_straight(body_or_driver, v: float, seconds: float, dt: float = 0.02) -> None:
    r = MODEL.geometry.wheel_radius
    for _ in range(round(seconds / dt)):
        if isinstance(body_or_driver, Body):
            body_or_driver.step(v / r, v / r, dt)
        else:
            body_or_driver.wheels(v / r, v / r)
            body_or_driver.advance(dt)


def test_drain_on_level_ground_is_rolling_work_plus_idle_power_over_capacity():
    body = Body(MODEL, (0.0, 0.0, 0.0), **PERFECT)
    drive_straight(body, 0.5, 10.0)
    p, g = MODEL.power, MODEL.geometry
    joules = g.mass * GRAVITY * p.rolling_resistance * 5.0 / p.efficiency + p.idle_power * 10.0
    charge = Charge(SPEC)
    charge.draw(body.energy)
    assert body.energy == pytest.approx(joules, rel=1e-9)
    assert charge.level == pytest.approx(1.0 - joules / 8000.0, rel=1e-9)
    assert charge.spare == pytest.approx((charge.level - 0.1) * 8000.0)


def test_the_sim_driver_rolls_up_the_slope_it_is_given():
    """E = m g D (C_rr + k) / η per metre of run on a constant grade k (cos α · 3-D length)."""
    k = 0.1

    def robot(slope):
        return DriverRobot(
            id="r1",
            model=MODEL,
            start=(0.0, 0.0, 0.0),
            seed=0,
            roughness=lambda x, y: 0.0,
            session=None,
            wake=lambda: None,
            slope=slope,
        )

    flat, uphill = SimDriver(), SimDriver()
    flat.setup(robot(None))
    uphill.setup(robot(lambda x, y, theta: k * math.cos(theta)))  # rises along +x
    for d in (flat, uphill):
        d.body = Body(MODEL, (0.0, 0.0, 0.0), **PERFECT)
        drive_straight(d, 0.5, 10.0)
    p, g = MODEL.power, MODEL.geometry
    rolled = g.mass * GRAVITY * 5.0 / math.sqrt(1 + k * k) / p.efficiency
    assert flat.odometry().energy == pytest.approx(
        rolled * math.sqrt(1 + k * k) * p.rolling_resistance + p.idle_power * 10.0, rel=1e-9
    )
    assert uphill.odometry().energy == pytest.approx(
        rolled * (p.rolling_resistance + k) + p.idle_power * 10.0, rel=1e-9
    )


def test_charging_adds_charge_power_over_capacity_up_to_full_and_a_flat_battery_stays_flat():
    charge = Charge(SPEC, 0.5)
    for _ in range(100):
        charge.put(0.1)  # 10 s at 300 W: 3 kJ of 8
    assert charge.level == pytest.approx(0.5 + 3000.0 / 8000.0)
    assert charge.charging_time == pytest.approx(10.0)
    for _ in range(100):
        charge.put(0.1)
    assert charge.level == 1.0 and charge.lowest == 0.5
    charge.draw(9000.0)
    assert charge.level == 0.0 and charge.depleted and charge.lowest == 0.0
    charge.put(10.0)
    charge.set(0.5)  # a measured charge after it went flat: flat it stays, as the robot did
    assert charge.depleted
    assert Charge(SPEC, 0.0).depleted


def test_path_energy_is_the_planners_cost_without_weights():
    """A row of cells up a plane z = k x: m g (run) (C_rr + k) / η; down it, clipped to 0."""
    res, k, n = 0.5, 0.05, 10
    cols = np.arange(n + 1)
    z = np.tile(k * res * cols, (3, 1))
    rough = np.zeros_like(z)
    model = RollingEnergy.of(MODEL)
    up = path_energy(model, z, rough, res, np.column_stack([np.ones(n + 1, int), cols]))
    p, g = MODEL.power, MODEL.geometry
    assert up == pytest.approx(
        g.mass * GRAVITY * n * res * (p.rolling_resistance + k) / p.efficiency
    )
    steep = np.tile(-0.2 * res * cols, (3, 1))
    down = path_energy(model, steep, rough, res, np.column_stack([np.ones(n + 1, int), cols]))
    assert down == 0.0
    assert path_energy(model, z, rough, res, [[1, 1]]) == 0.0
    assert flat_energy(model, 2.0) == pytest.approx(
        g.mass * GRAVITY * 2.0 * p.rolling_resistance / p.efficiency
    )


# -- the recharge set ----------------------------------------------------------------------
def test_need_runs_from_0_at_recharge_to_to_1_at_the_reserve():
    assert need(0.9, SPEC) == 0.0 and need(0.95, SPEC) == 0.0
    assert need(0.1, SPEC) == pytest.approx(1.0)
    assert need(0.5, SPEC) == pytest.approx(0.5)
    assert need(0.0, SPEC) == pytest.approx(1.125)
    assert recharge_impatience(0.5, SPEC, 2.0, stranded=False) == pytest.approx(1.0)
    assert recharge_impatience(0.5, SPEC, 2.0, stranded=True) == pytest.approx(2.0)
    assert recharge_impatience(0.95, SPEC, 2.0, stranded=True) == pytest.approx(2.0)


def test_recharge_motivation_reaches_theta_after_theta_over_delta_fast_times_need():
    engine = RechargeSet(theta=10.0, delta_fast=2.0, battery=SPEC)
    dt, t, fired = 0.1, 0.0, None
    while fired is None and t < 100.0:
        if engine.update(t, 0.5, False, feedback=True, suppressed=False):
            fired = t
        t = round(t + dt, 9)
    assert fired == pytest.approx(10.0 / (2.0 * 0.5), abs=dt)  # 10 s
    engine.update(t + dt, 0.5, False, feedback=True, suppressed=True)  # a task set is active
    assert engine.m == 0.0
    engine.update(t + 2 * dt, 0.5, False, feedback=False, suppressed=False)
    assert engine.m == 0.0


# -- charger claims ------------------------------------------------------------------------
def test_charger_claims_rank_by_claim_time_then_id_and_slots_go_to_the_first():
    book = ChargerBook("r2", {"dock": 1, "pad": 2}, stale=3.0)
    book.claim("dock", 10.0)
    book.hear("r1", 10.0, "dock", None)  # the same instant: the lower id holds the slot
    assert book.queue("dock", 10.0) == ["r1", "r2"]
    assert book.my_slot(10.0) is None and book.free("dock", 10.0) == 0
    book.hear("r1", 10.5, None, None)  # r1 let go
    assert book.my_slot(10.5) == 0
    book.hear("r0", 11.0, "dock", None)  # later, though a lower id: it queues
    assert book.queue("dock", 11.0) == ["r2", "r0"]
    book.claim("pad", 12.0)
    book.hear("r3", 12.0, "pad", 1)  # r3 announced slot 1: it keeps it, r2 takes 0
    assert book.assignment("pad", 12.0) == {"r2": 0, "r3": 1} and book.my_slot(12.0) == 0
    assert book.free("pad", 12.0) == 1
    assert book.queue("pad", 16.0) == ["r2"]  # r3 unheard for longer than stale
    book.hear("r3", 16.5, "pad", 1)
    book.lost("r3")
    assert book.queue("pad", 16.5) == ["r2"]
    book.hear("r4", 17.0, "elsewhere", None)  # a charger the mission does not have
    assert "r4" not in book.claims


def test_a_chargers_queue_serves_the_lowest_charge_first_and_never_bumps_a_holder():
    book = ChargerBook("r1", {"dock": 1}, stale=3.0)
    book.claim("dock", 1.0, charge=0.5)
    assert book.my_slot(1.0) == 0  # r1 holds the slot, and announces it
    book.hear("r2", 2.0, "dock", None, charge=0.4)
    book.hear("r3", 3.0, "dock", None, charge=0.05)  # later, but nearly flat
    book.hear("r4", 3.0, "dock", None, charge=0.05)
    assert book.queue("dock", 3.0) == ["r1", "r3", "r4", "r2"]
    book.claim(None, 4.0)  # r1 charged: the nearly flat one is next
    assert book.assignment("dock", 4.0) == {"r3": 0}


def test_slots_of_a_charger_stand_apart_on_a_ring():
    spacing = slot_spacing([0.4, 1.0], [0.5, 0.5])
    assert spacing == pytest.approx(2.0 + 0.5 + 0.5)
    assert slot_points(Charger(id="c", at=(5.0, 5.0)), spacing) == [(5.0, 5.0)]
    ring = slot_points(Charger(id="c", at=(5.0, 5.0), slots=3), spacing)
    gaps = [math.dist(ring[i], ring[(i + 1) % 3]) for i in range(3)]
    assert gaps == pytest.approx([spacing] * 3)


# -- energy of a task ----------------------------------------------------------------------
class Plain(Behavior):
    """A third-party behaviour with the base class's estimate: straight legs at top speed."""

    name = "plain"


def test_a_behaviours_energy_is_its_legs_terrain_energy_and_idle_power_over_its_estimate():
    handle = SimpleNamespace(navigator=None, task_progress=lambda task: 0.0)
    behavior = Plain()
    behavior.setup(handle)
    task = SimpleNamespace(id="t", site=(3.0, 4.0), goal=None, params=None, work=10.0)
    joules = behavior.energy(task, (0.0, 0.0, 0.0), MODEL)
    seconds = 5.0 / MODEL.limits.v_max + 10.0
    expected = flat_energy(RollingEnergy.of(MODEL), 5.0) + MODEL.power.idle_power * seconds
    assert joules == pytest.approx(expected)


# -- validation ----------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("battery", "key_path", "words"),
    [
        ("[battery]\nreserve = 0.1\ncharge_power = 0.3\n", "battery.capacity", ["missing"]),
        (BATTERY.replace("reserve = 0.1", "reserve = 1.5"), "battery.reserve", ["<= 1"]),
        (BATTERY.replace("reserve = 0.1", "reserve = 0.95"), "battery.reserve", ["recharge_to"]),
        (BATTERY.replace("capacity = 8.0", 'capacity = "big"'), "battery.capacity", ["a number"]),
        (
            BATTERY.replace("charge_power = 0.3", "charge_power = 0.01"),
            "battery.charge_power",
            ["idle_power (15 W)", "found 10 W"],
        ),
        (BATTERY.replace("recharge_to = 0.9", "recharge_to = 0"), "battery.recharge_to", ["> 0"]),
        (BATTERY + "volts = 24\n", "battery.volts", ["unknown key"]),
    ],
)
def test_battery_keys_are_validated_in_the_robot_file(tmp_path, battery, key_path, words):
    path = tmp_path / "rover-e.toml"
    path.write_text(ROVER + battery)
    problem_at(problems(load_robot_model, path), key_path, *words)


@pytest.mark.parametrize(
    ("old", "new", "key_path", "words"),
    [
        (
            'id = "dock"\nat = [3.0, 3.0]',
            'id = "dock"\nat = [3.0, 3.0]\nslots = 0',
            "chargers[0].slots",
            [">= 1"],
        ),
        ("at = [3.0, 3.0]", "at = [3.0, 30.0]", "chargers[0].at", ["on the terrain", "30"]),
        ("at = [3.0, 3.0]", "at = [3.0]", "chargers[0].at", ["2 values"]),
        ('id = "dock"', 'id = "dock 1"', "chargers[0].id", ["matching"]),
        (
            "at = [3.0, 3.0]\n",
            'at = [3.0, 3.0]\n\n[[chargers]]\nid = "dock"\nat = [5.0, 5.0]\n',
            "chargers[1].id",
            ["duplicate charger id 'dock'"],
        ),
        ('[[chargers]]\nid = "dock"\nat = [3.0, 3.0]\n', "", "chargers", ["r1", "[[chargers]]"]),
        (
            'behaviors = ["survey"]',
            'behaviors = ["survey"]\ncharge = 1.5',
            "robots[0].charge",
            ["<= 1"],
        ),
        (
            'behaviors = ["survey"]',
            'behaviors = ["survey", "recharge"]',
            "robots[0].behaviors[1]",
            ["implicitly"],
        ),
    ],
)
def test_charger_and_charge_keys_are_validated(tmp_path, old, new, key_path, words):
    assert old in MISSION
    found = problems(load_mission, mission_file(tmp_path, MISSION.replace(old, new)))
    problem_at(found, key_path, *words)


def test_a_charge_or_chargers_without_a_battery_are_refused(tmp_path):
    text = MISSION.replace('behaviors = ["survey"]', 'behaviors = ["survey"]\ncharge = 0.5')
    found = problems(load_mission, mission_file(tmp_path, text, battery=""))
    problem_at(found, "robots[0].charge", "no [battery]")
    problem_at(found, "chargers", "a robot with a [battery]")


def test_chargers_in_forbidden_space_or_walled_off_are_named(tmp_path):
    zone = '[[prohibited]]\nid = "pit"\nshape = "circle"\ncenter = [3.0, 3.0]\nradius = 1.0\n'
    mission = load_mission(mission_file(tmp_path, MISSION + zone))
    found = problems(check_feasible, mission)
    problem_at(found, "chargers[0].at", "forbidden space for every robot with a battery")
    problem_at(found, "robots[0].start", "can reach no charger")
    ring = "\n".join(  # a wall of prohibited discs round the charger
        f'[[prohibited]]\nid = "w{i}"\nshape = "circle"\ncenter = [{6 + 4 * math.cos(a):.2f}, '
        f"{6 + 4 * math.sin(a):.2f}]\nradius = 1.0\n"
        for i, a in enumerate(np.linspace(0, 2 * math.pi, 24, endpoint=False))
    )
    walled = MISSION.replace("at = [3.0, 3.0]", "at = [6.0, 6.0]") + ring
    found = problems(check_feasible, load_mission(mission_file(tmp_path, walled)))
    problem_at(found, "chargers[0].at", "no robot with a battery can reach it")


def test_a_task_that_no_robot_could_do_and_come_back_from_on_a_full_battery_is_named(tmp_path):
    mission = load_mission(mission_file(tmp_path))
    check_energy(mission)  # 20 m there and back: a fraction of 8 kJ
    small = load_mission(mission_file(tmp_path, battery=BATTERY.replace("8.0", "1.0")))
    text = problem_at(problems(check_energy, small), "tasks[0]", "'look'", "r1", "'dock'")
    assert "full battery holds 0.9 kJ above its reserve" in text
    needs = float(text.split("needs ")[1].split(" kJ")[0])
    assert 1.0 < needs < 3.0  # about 22 m of rolling at 59 J/m and idle power


# -- the summary, the live view, the fault -------------------------------------------------
def state(t: float, charge: float | None, **battery) -> State:
    return State(
        robot="r1", tick=round(t * 10), t=t, pose=[0.0, 0.0, 0.0], v=0.0, omega=0.0,
        wheels=[0.0, 0.0], distance=0.0, energy=0.0, clearance=None, task=None, replans=0,
        takeovers=0, team_sent=0, sent=0, received=0, dropped=0, refused=0, charge=charge,
        **battery,
    )  # fmt: skip


def test_summary_keys_of_a_robot_with_a_battery_and_none_for_one_without():
    entry = RobotEntry("r1")
    for t, c in ((0.1, 0.8), (0.2, 0.3), (0.3, 0.6)):
        entry.update(state(t, c, charges=1, charging_time=12.5))
    s = entry.summary()
    assert (s["min_charge"], s["charges"], s["charging_time"], s["depleted"]) == (
        0.3,
        1,
        12.5,
        False,
    )
    plain = RobotEntry("r2")
    plain.update(state(0.1, None))
    assert not {"min_charge", "charges", "charging_time", "depleted"} & set(plain.summary())


def test_the_live_view_shows_each_robots_charge_and_a_flat_one_as_depleted(tmp_path):
    mission = load_mission(mission_file(tmp_path))
    out = io.StringIO()
    view = LiveView(mission, out, tty=False, period=0.0)
    robots = {"r1": RobotView(task=None, v=0.0, t=1.0, charge=0.42)}
    view.feed(SimpleNamespace(message=View(t=1.0, robots=robots, tasks={}), kind="view"))
    assert any("charge  42%" in line for line in view.lines())
    robots["r1"] = RobotView(task=None, v=0.0, t=2.0, charge=0.0)
    view.feed(SimpleNamespace(message=View(t=2.0, robots=robots, tasks={}), kind="view"))
    view.feed(SimpleNamespace(message=None, kind="alive", ident="r1", alive=False))
    assert any("depleted" in line for line in view.lines())


def test_the_battery_fault_names_a_charge():
    fault = parse_fault("r1@20:battery:0.02")
    assert (fault.robot, fault.kind, fault.arg) == ("r1", "battery", 0.02)
    with pytest.raises(ValueError, match="CHARGE"):
        parse_fault("r1@20:battery:1.5")


def test_a_ros2_sim_base_reports_its_batterys_charge_and_charges_docked_at_a_slot(tmp_path):
    """cams ros2-sim serves the model's [battery] as BatteryState: drained, and docked, charged."""
    from cams.runtime.ros2_sim import HALT, SimBase, SimConfig

    text = MISSION.replace("start = [2.0, 2.0, 0.0]", "start = [3.0, 3.0, 0.0]\ncharge = 0.5")
    mission = load_mission(mission_file(tmp_path, text))
    base = SimBase(mission, SimConfig(robot="r1", namespace="r1"), now=0.0)
    assert base.battery(0).percentage == pytest.approx(0.5)
    base.command = HALT
    for k in range(1, 101):
        base.advance(k * 0.1)  # 10 s halted at the charger's slot: 300 W in, 15 W idle out
    assert base.battery(0).percentage == pytest.approx(0.5 + (3000.0 - 150.0) / 8000.0)
    assert base.battery(0).capacity == pytest.approx(8000.0 / 3600.0 / 24.0)  # Ah at 24 V


def battery_of(tmp_path, driver):
    """A NodeBattery on a stand-in node (no bus): the mission's r1 with ``driver``."""
    from cams.runtime.battery import NodeBattery

    mission = load_mission(mission_file(tmp_path))
    node = SimpleNamespace(
        id="r1",
        mission=mission,
        model=mission.model_of("r1"),
        spec=mission.robot("r1"),
        driver=driver,
        alliance=SimpleNamespace(sets={}),
        ended=None,
        time=0.0,
    )
    return NodeBattery(node)


def test_a_real_bodys_charge_is_what_its_driver_reports(tmp_path):
    """driver = "ros2": the charge is BatteryState.percentage (Driver.battery), not the drain."""
    reading = {"level": 0.8}
    driver = SimpleNamespace(
        steppable=False,
        battery=lambda: reading["level"],
        odometry=lambda: SimpleNamespace(energy=1e6),  # a drain this large would empty it
    )
    battery = battery_of(tmp_path, driver)
    battery.tick(0.1)
    assert battery.charge.level == 0.8 and not battery.charge.depleted
    battery.plugged = "dock/0"
    reading["level"] = 0.85
    battery.tick(0.1)
    assert battery.charge.level == 0.85 and battery.charge.charging_time == pytest.approx(0.1)
    assert battery.state() == dict(charge=0.85, charges=0, charging_time=0.1, depleted=False)


def test_a_restarted_node_takes_up_its_charge_and_pays_no_energy_twice(tmp_path):
    drawn = {"energy": 0.0}
    driver = SimpleNamespace(
        steppable=True, battery=lambda: None, odometry=lambda: SimpleNamespace(**drawn)
    )
    battery = battery_of(tmp_path, driver)
    drawn["energy"] = 5000.0  # the driver resumed at the energy drawn before the restart
    battery.resume(state(40.0, 0.4, charges=2, charging_time=30.0))
    battery.tick(0.1)
    assert battery.charge.level == pytest.approx(0.4) and battery.charge.charges == 2
    drawn["energy"] = 5080.0
    battery.tick(0.1)
    assert battery.charge.level == pytest.approx(0.4 - 80.0 / 8000.0)
