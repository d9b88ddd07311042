import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cams.config.robot_model import load_robot_model
from cams.motion.control import TrackingController, error_posture, saturate, sinc
from cams.motion.segments import ARC, LINE, Segment
from cams.motion.trajectory import Trajectory, trajectory_from_path
from cams.world.kinematics import body_velocity, wheel_speeds
from cams.world.sim import Body

MODELS = {name: load_robot_model(f"robots/{name}.toml") for name in ("atrv-mini", "hauler")}
ATRV = MODELS["atrv-mini"]
SETTLED = (0.02, 0.02, math.radians(1.0))  # |x_e|, |y_e| < 2 cm, |theta_e| < 1 degree
CORNERS = [(sx, sy, st * math.radians(60)) for sx in (1, -1) for sy in (1, -1) for st in (1, -1)]
PERFECT = dict(
    wheel_radius_error=0.0, track_width_error=0.0, wheel_speed_noise=0.0, pose_noise=0.0, slip=0.0
)

angles = st.floats(-10, 10)
coords = st.floats(-100, 100)


@given(ref=st.tuples(coords, coords, angles), cur=st.tuples(coords, coords, angles))
def test_error_posture_is_the_reference_in_the_robot_frame(ref, cur):
    xe, ye, te = error_posture(ref, cur)
    c, s = math.cos(cur[2]), math.sin(cur[2])
    rot = np.array([[c, s], [-s, c]])  # eq. (5)
    assert np.allclose([xe, ye], rot @ (np.array(ref[:2]) - cur[:2]), atol=1e-9)
    assert -math.pi < te <= math.pi
    assert math.isclose(math.cos(te), math.cos(ref[2] - cur[2]), abs_tol=1e-9)
    assert math.isclose(math.sin(te), math.sin(ref[2] - cur[2]), abs_tol=1e-9)


def test_sinc_is_smooth_through_zero():
    for x in (0.0, 1e-9, 1e-5, -1e-4, 1e-3, 0.5, -2.0):
        assert sinc(x) == pytest.approx(1.0 if x == 0 else math.sin(x) / x, rel=1e-12)


@settings(max_examples=300)
@given(
    v=st.floats(-50, 50),
    w=st.floats(-50, 50),
    pv=st.floats(-1, 1),
    pw=st.floats(-2, 2),
    dt=st.floats(1e-4, 0.5),
)
def test_saturation_enforces_all_four_limits(v, w, pv, pw, dt):
    lim = ATRV.limits
    sv, sw = saturate(v, w, pv, pw, dt, lim)
    assert abs(sv) <= lim.v_max and abs(sw) <= lim.omega_max
    assert abs(sv - pv) <= lim.a_max * dt + 1e-12 and abs(sw - pw) <= lim.gamma_max * dt + 1e-12
    feasible = (
        abs(v) <= lim.v_max
        and abs(w) <= lim.omega_max
        and abs(v - pv) <= lim.a_max * dt - 1e-9
        and abs(w - pw) <= lim.gamma_max * dt - 1e-9
    )
    if feasible:
        assert (sv, sw) == (v, w)  # a feasible command passes unchanged
    # the result lies on the step from the previous command toward the magnitude-scaled one,
    # so the commanded curvature is kept: cross product of the two directions is zero
    k = max(1.0, abs(v) / lim.v_max, abs(w) / lim.omega_max)
    tv, tw = v / k - pv, w / k - pw
    assert abs((sv - pv) * tw - (sw - pw) * tv) <= 1e-9 * max(1.0, abs(tv) + abs(tw)) ** 2


@given(v=st.floats(-2, 2), w=st.floats(-3, 3))
def test_wheel_speeds_invert_the_drive(v, w):
    g = ATRV.geometry
    wl, wr = wheel_speeds(v, w, ATRV)
    assert np.allclose(body_velocity(wl, wr, g.wheel_radius, g.track_width), (v, w), atol=1e-12)
    # eq. (8) by hand: the wheels' rim speeds differ by d_w * omega
    assert (wr - wl) * g.wheel_radius == pytest.approx(g.track_width * w, abs=1e-12)


def track(model, tr, offset, seed=1, **body):
    """Closed loop at the control rate; errors of the TRUE pose against the reference."""
    x, y, th = tr.table[0].x, tr.table[0].y, tr.table[0].theta
    b = Body(model, (x + offset[0], y + offset[1], th + offset[2]), seed=seed, **body)
    ctl = TrackingController(model)
    dt = 1.0 / model.tracking.control_rate
    n = int(math.ceil(tr.duration / dt))
    err = np.empty((n, 3))
    for k in range(n):
        t = tr.t_start + k * dt
        v, w = ctl.command(tr.sample(t), b.measured_pose(), dt)
        b.step(*wheel_speeds(v, w, model), dt)
        err[k] = error_posture(tr.sample(t + dt)[:3], b.pose)
    return err


def settle_index(err):
    """First step after which every error stays below SETTLED (None if it never does)."""
    bad = np.flatnonzero(np.any(np.abs(err) >= SETTLED, axis=1))
    k = 0 if bad.size == 0 else bad[-1] + 1
    return k if k < len(err) else None


def arc_trajectory(radius, sweep, v, a):
    """A hand-written arc table: ramp up, cruise, ramp down, on one circle (closed forms)."""
    up = v * v / (2 * a)
    rows = [Segment(0, LINE, "start", (0, 0, 0, 0), 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)]
    s = t = 0.0
    for length, v1 in ((up, v), (radius * sweep - 2 * up, v), (up, 0.0)):
        t += 2 * length / (rows[-1].v + v1)
        s += length
        phi = s / radius
        rows.append(
            Segment(
                len(rows),
                ARC,
                "path",
                (0.0, radius, radius, length / radius),
                radius * math.sin(phi),
                radius - radius * math.cos(phi),
                phi,
                v1,
                v1 / radius,
                t,
            )
        )
    return Trajectory(rows)


@pytest.mark.parametrize("name", sorted(MODELS))
@pytest.mark.parametrize("shape", ["line", "arc"])
def test_converges_from_large_initial_errors(name, shape):
    model = MODELS[name]
    vmax = model.limits.v_max
    if shape == "line":
        tr = trajectory_from_path(
            np.array([[0.0, 0.0], [60.0 * vmax, 0.0]]), model, start_theta=0.0
        )
    else:
        tr = arc_trajectory(8.0, 1.5 * math.pi, 0.7 * vmax, 0.8 * model.limits.a_max)
    for offset in CORNERS:
        err = track(model, tr, offset, **PERFECT)
        k = settle_index(err)
        assert k is not None, f"{name} {shape} from {offset}: never settles"
        # settled well before the end, and stays settled through the ramp-down to rest
        assert k * (1.0 / model.tracking.control_rate) < 0.6 * tr.duration, (offset, k)


@pytest.mark.parametrize("name", sorted(MODELS))
def test_rms_lateral_error_bounded_under_model_errors_and_noise(name):
    model = MODELS[name]
    pts = np.array([[0, 0], [12, 0], [12, 10], [24, 14], [30, 4]], float) * model.limits.v_max
    tr = trajectory_from_path(pts, model, start_theta=0.0)
    c2, d = model.tracking.c2, model.geometry.track_width
    for left, right in [(0.05, -0.05), (-0.05, 0.05), (0.05, 0.05), (-0.05, -0.05)]:
        err = track(
            model,
            tr,
            (0.0, 0.0, 0.0),
            seed=3,
            wheel_radius_error=(left, right),
            track_width_error=0.03,
            wheel_speed_noise=0.05,
            pose_noise=0.005,
            slip=0.0,
        )
        # Unequal wheels turn at (e_R - e_L) v / d_w while commanded straight; the law has
        # no integral term, so it settles where c2 v y_e cancels that:
        # y_ss = |e_R - e_L| / (c2 d_w).
        # Bound: 1.2 y_ss plus 2 cm for the noise, the corners and the ramps.
        bound = 1.2 * abs(right - left) / (c2 * d) + 0.02
        rms = float(np.sqrt(np.mean(err[:, 1] ** 2)))
        assert rms < bound, ((left, right), rms, bound)
