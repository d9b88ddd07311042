import math

import numpy as np
import pytest

from cams.config.robot_model import load_robot_model
from cams.world.kinematics import wheel_speeds
from cams.world.sim import Body, Normals

MODEL = load_robot_model("robots/atrv-mini.toml")
PERFECT = dict(
    wheel_radius_error=0.0, track_width_error=0.0, wheel_speed_noise=0.0, pose_noise=0.0, slip=0.0
)
DT = 0.02


def drive(body, v, w, seconds, **kw):
    for _ in range(int(round(seconds / DT))):
        body.step(*wheel_speeds(v, w, MODEL), DT, **kw)
    return body.pose


def test_straight_and_circle_follow_the_unicycle_exactly():
    b = Body(MODEL, (1.0, 2.0, math.pi / 6), **PERFECT)
    x, y, th = drive(b, 0.8, 0.0, 5.0)
    c, s = math.cos(math.pi / 6), math.sin(math.pi / 6)
    assert (x, y, th) == pytest.approx((1 + 4 * c, 2 + 4 * s, math.pi / 6), abs=1e-12)
    b = Body(MODEL, (0.0, 0.0, 0.0), **PERFECT)
    v, w = 0.5, 0.25  # radius 2 m, full turn in 8 pi s
    poses = [drive(b, v, w, 0.02) for _ in range(int(round(8 * math.pi / 0.02)))]
    xy = np.array(poses)[:, :2]
    assert np.abs(np.hypot(xy[:, 0], xy[:, 1] - 2.0) - 2.0).max() < 1e-9
    assert b.odometer == pytest.approx(v * len(poses) * DT)


def test_wheel_radius_and_track_errors_bend_the_motion():
    e = 0.05
    b = Body(MODEL, (0.0, 0.0, 0.0), **{**PERFECT, "wheel_radius_error": (e, -e)})
    v = 0.5
    drive(b, v, 0.0, 1.0)
    # left wheel rolls (1+e) r w, right (1-e) r w: it turns right at 2 e v / d_w
    assert b.omega == pytest.approx(-2 * e * v / MODEL.geometry.track_width)
    b = Body(MODEL, (0.0, 0.0, 0.0), **{**PERFECT, "track_width_error": 0.1})
    drive(b, 0.0, 1.0, 1.0)
    assert b.omega == pytest.approx(1.0 / 1.1)


def test_noise_is_seeded_and_has_the_configured_spread():
    runs = []
    for seed in (4, 4, 5):
        b = Body(MODEL, (0.0, 0.0, 0.0), seed=seed, **{**PERFECT, "wheel_speed_noise": 0.1})
        runs.append(drive(b, 0.5, 0.2, 3.0))
    assert runs[0] == runs[1] and runs[0] != runs[2]
    b = Body(MODEL, (1.0, 1.0, 0.5), seed=1, **{**PERFECT, "pose_noise": 0.01})
    m = np.array([b.measured_pose() for _ in range(20000)]) - (1.0, 1.0, 0.5)
    assert m[:, :2].std(axis=0) == pytest.approx([0.01, 0.01], rel=0.05)
    assert m[:, 2].std() == pytest.approx(0.01 / MODEL.geometry.track_width, rel=0.05)
    assert np.abs(m.mean(axis=0)).max() < 5e-4


def test_slip_loses_motion_on_rough_ground():
    b = Body(MODEL, (0.0, 0.0, 0.0), **{**PERFECT, "slip": 0.2})
    drive(b, 0.5, 0.0, 2.0, roughness=MODEL.limits.max_roughness)
    assert b.odometer == pytest.approx(0.8 * 1.0)


def test_energy_is_rolling_resistance_work_plus_idle():
    b = Body(MODEL, (0.0, 0.0, 0.0), **PERFECT)
    drive(b, 0.5, 0.0, 4.0, roughness=0.02)
    p, g = MODEL.power, MODEL.geometry
    crr = p.rolling_resistance + p.roughness_gain * 0.02
    expected = g.mass * 9.81 * crr * 2.0 / p.efficiency + p.idle_power * 4.0
    assert b.energy == pytest.approx(expected, rel=1e-9)
    uphill = Body(MODEL, (0.0, 0.0, 0.0), **PERFECT)
    drive(uphill, 0.5, 0.0, 4.0, slope=0.1)
    downhill = Body(MODEL, (0.0, 0.0, 0.0), **PERFECT)
    drive(downhill, 0.5, 0.0, 4.0, slope=-0.5)
    assert uphill.energy > b.energy and downhill.energy == pytest.approx(p.idle_power * 4.0)


def test_a_held_body_stands_still_and_draws_only_idle_power():
    """Parked with wheels commanded to zero: no wheel noise creeps it away (a step would)."""
    held, stepped = Body(MODEL, (1.0, 2.0, 0.5), seed=3), Body(MODEL, (1.0, 2.0, 0.5), seed=3)
    assert held.wheel_speed_noise > 0.0  # the model's own noise: stepping at zero moves it
    for _ in range(50):
        held.hold(DT)
        stepped.step(0.0, 0.0, DT)
    assert held.pose == (1.0, 2.0, 0.5) and held.v == held.omega == 0.0
    assert stepped.pose != pytest.approx(held.pose, abs=1e-9)
    assert held.energy == pytest.approx(MODEL.power.idle_power * 50 * DT, rel=1e-12)
    assert held.time == pytest.approx(50 * DT) and held.odometer == 0.0


def test_block_draws_are_the_generators_own_stream():
    normals = Normals(np.random.default_rng(7), block=5)  # takes straddle the blocks
    taken = [x for k in (3, 2, 3, 1, 4, 2, 3) for x in normals.take(k)]
    assert taken == np.random.default_rng(7).standard_normal(20)[: len(taken)].tolist()
