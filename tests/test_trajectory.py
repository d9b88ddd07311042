import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from cams.config.robot_model import load_robot_model
from cams.motion.geometry import grid_lookup, waypoints
from cams.motion.segments import ARC, CLOTHOID, LINE, Segment
from cams.motion.trajectory import Trajectory, TrajectoryError, trajectory_from_path

MODEL = load_robot_model("robots/atrv-mini.toml")
LIM = MODEL.limits
HEADROOM = 0.8  # trajectory_from_path's default
DT = 1e-3
TOL = 1e-6  # absolute tolerance on every limit: float rounding only, the profile is analytic


def dense(tr: Trajectory) -> tuple[np.ndarray, np.ndarray]:
    t = np.arange(tr.t_start - 0.5, tr.t_end + 0.5, DT)
    return t, tr.samples(t)


def disc(cx: float, cy: float, r: float):
    return lambda xy: np.hypot(xy[:, 0] - cx, xy[:, 1] - cy) <= r


paths = (
    st.lists(st.tuples(st.floats(-20, 20), st.floats(-20, 20)), min_size=2, max_size=7)
    .map(lambda p: np.array(p, dtype=float))
    .filter(lambda p: np.all(np.hypot(*np.diff(p, axis=0).T) > 0.3))
)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    pts=paths,
    theta0=st.floats(-math.pi, math.pi),
    goal=st.none() | st.floats(-3, 3),
    slow=st.tuples(st.floats(-15, 15), st.floats(-15, 15), st.floats(1, 6)),
    rough=st.tuples(st.floats(-15, 15), st.floats(-15, 15), st.floats(1, 6)),
)
def test_every_sample_respects_every_limit(pts, theta0, goal, slow, rough):
    tr = trajectory_from_path(
        pts,
        MODEL,
        start_theta=theta0,
        goal_theta=goal,
        slow_zone_fn=disc(*slow),
        rough_fn=disc(*rough),
        tolerance=0.05,
    )
    t, s = dense(tr)
    x, y, th, v, w = s.T
    assert np.all(np.abs(v) <= LIM.v_max + TOL)
    assert np.all(np.abs(w) <= LIM.omega_max + TOL)
    # finite differences never exceed the sup of the derivative (mean value theorem)
    assert np.all(np.abs(np.diff(v)) / DT <= LIM.a_max + TOL)
    assert np.all(np.abs(np.diff(w)) / DT <= LIM.gamma_max + TOL)
    # caps inside the zones; points within one sampling step (tolerance/4) of a zone's
    # edge are not judged, since zones are sampled along the curve at that step
    deep_slow = disc(slow[0], slow[1], slow[2] - 0.0125)(s[:, :2])
    deep_rough = disc(rough[0], rough[1], rough[2] - 0.0125)(s[:, :2])
    assert np.all(v[deep_slow] <= MODEL.safety.v_safe + TOL)
    assert np.all(np.abs(w[deep_rough]) <= MODEL.safety.omega_safe + TOL)
    # continuity of position and (unwrapped) heading
    assert np.all(np.hypot(np.diff(x), np.diff(y)) <= LIM.v_max * DT + TOL)
    assert np.all(np.abs(np.diff(th)) <= LIM.omega_max * DT + TOL)
    # rest to rest, from the first point to the last
    assert s[0, 3] == s[-1, 3] == 0.0 and s[0, 4] == s[-1, 4] == 0.0
    assert np.allclose(s[0, :3], [*pts[0], theta0], atol=1e-9)
    assert np.allclose(s[-1, :2], pts[-1], atol=1e-6)
    if goal is not None:
        assert abs(math.remainder(s[-1, 2] - goal, math.tau)) < 1e-9
    assert {r.type for r in tr.table} <= {LINE, ARC, CLOTHOID}


@pytest.mark.parametrize("length", [0.1, 0.5, 1.2, 3.0, 25.0, 400.0])
@pytest.mark.parametrize("headroom", [1.0, HEADROOM])
def test_straight_run_takes_the_trapezoid_closed_form(length, headroom):
    tr = trajectory_from_path(
        np.array([[2.0, 1.0], [2.0 + length, 1.0]]), MODEL, start_theta=0.0, headroom=headroom
    )
    v, a = headroom * LIM.v_max, headroom * LIM.a_max
    expected = length / v + v / a if length >= v * v / a else 2.0 * math.sqrt(length / a)
    assert tr.duration == pytest.approx(expected, rel=1e-12)
    assert tr.length == pytest.approx(length, rel=1e-12)
    assert all(r.type == LINE for r in tr.table)


def test_point_turn_takes_the_trapezoid_closed_form():
    angle = 2.5
    tr = trajectory_from_path(
        np.array([[0.0, 0.0]]), MODEL, start_theta=0.0, goal_theta=angle, headroom=1.0
    )
    w, g = LIM.omega_max, LIM.gamma_max
    expected = angle / w + w / g if angle >= w * w / g else 2.0 * math.sqrt(angle / g)
    assert tr.duration == pytest.approx(expected, rel=1e-12)
    assert tr.end_pose[2] == pytest.approx(angle)


def test_sample_matches_the_vectorised_sampler_and_rests_outside_its_span():
    tr = trajectory_from_path(
        np.array([[0, 0], [5, 0], [5, 5], [9, 1]], float), MODEL, start_theta=1.0, goal_theta=-2.0
    )
    t = np.linspace(tr.t_start - 1, tr.t_end + 1, 777)
    one = np.array([tr.sample(ti) for ti in t])
    assert np.abs(one - tr.samples(t)).max() < 1e-12
    assert tr.sample(-5.0) == (0.0, 0.0, 1.0, 0.0, 0.0)
    assert tr.sample(tr.t_end + 5) == (*tr.end_pose, 0.0, 0.0)


def test_arc_rows_sample_on_the_circle():
    """A hand-written table (independent closed-form circle) samples onto its circle."""
    r, v = 2.0, 0.5
    seg = Segment
    a = LIM.a_max
    up = v * v / (2 * a)  # arc length of each ramp
    rows = [seg(0, LINE, "start", (0, 0, 0, 0), 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)]
    s, t = 0.0, 0.0
    for length, v1 in ((up, v), (3.0, v), (up, 0.0)):
        v0 = rows[-1].v
        s += length
        t += 2 * length / (v0 + v1)
        phi = s / r
        rows.append(
            seg(
                len(rows),
                ARC,
                "path",
                (0.0, r, r, length / r),
                r * math.sin(phi),
                r - r * math.cos(phi),
                phi,
                v1,
                v1 / r,
                t,
            )
        )
    tr = Trajectory(rows)
    _, smp = dense(tr)
    assert np.abs(np.hypot(smp[:, 0], smp[:, 1] - r) - r).max() < 1e-12
    assert np.allclose(smp[:, 4] * r, smp[:, 3], atol=1e-12)
    assert tr.length == pytest.approx(2 * up + 3.0)


def test_waypoints_drop_collinear_points_and_keep_corners():
    pts = np.array([[0, 0], [1, 0], [2, 0], [3, 0.01], [4, 0], [4, 1], [4, 2], [4, 2]], float)
    w = waypoints(pts, tolerance=0.05)
    assert w.tolist() == [[0, 0], [4, 0], [4, 2]]


def test_smoothed_curve_stays_out_of_forbidden_cells():
    res = 0.5
    mask = np.zeros((40, 40), bool)
    mask[10:30, 10:30] = True  # a block; the path hugs its corner at cell (9, 9)... (9, 30)
    forbidden = grid_lookup(mask, res)
    cells = [(9, c) for c in range(2, 31)] + [(r, 30) for r in range(9, 1, -1)]
    cells = [(r, c) for r, c in cells]
    # go along row 9 under the block, then turn up at column 30... past its right side:
    cells = [(9, c) for c in range(2, 31)] + [(r, 30) for r in range(10, 38)]
    pts = np.array([(c * res, r * res) for r, c in cells], float)
    assert not forbidden(pts).any()
    tr = trajectory_from_path(pts, MODEL, start_theta=0.0, forbidden_fn=forbidden)
    _, smp = dense(tr)
    assert not forbidden(smp[:, :2]).any()
    # without the mask the fillet cuts the block's corner: the check is doing the work
    loose = trajectory_from_path(pts, MODEL, start_theta=0.0)
    assert forbidden(dense(loose)[1][:, :2]).any()


def test_grid_lookup_uses_nearest_sample_and_outside_value():
    mask = np.zeros((3, 4), bool)
    mask[2, 1] = True
    f = grid_lookup(mask, 0.5, (10.0, 20.0), outside=True)
    got = f(np.array([[10.5, 21.0], [10.7, 21.2], [10.0, 20.0], [9.0, 20.0], [12.0, 20.0]]))
    assert got.tolist() == [True, True, False, True, True]


@settings(max_examples=20, deadline=None)
@given(pts=paths, theta0=st.floats(-3, 3), t0=st.floats(-100, 100))
def test_csv_and_json_round_trip_losslessly(pts, theta0, t0):
    tr = trajectory_from_path(pts, MODEL, start_theta=theta0, t0=t0, goal_theta=0.3)
    assert Trajectory.from_csv(tr.to_csv()) == tr
    assert Trajectory.from_json(tr.to_json()) == tr
    assert Trajectory.from_csv(tr.to_csv()).table == tr.table


def test_bad_tables_name_the_row():
    tr = trajectory_from_path(np.array([[0, 0], [3, 0]], float), MODEL, start_theta=0.0)
    recs = tr.to_records()
    recs[2][12] += 1.0  # row 2 now ends a second late: its speeds no longer cover it
    with pytest.raises(TrajectoryError, match="row 2"):
        Trajectory.from_records(recs)
    with pytest.raises(TrajectoryError, match="header"):
        Trajectory.from_csv("a,b\n1,2\n")
    with pytest.raises(TrajectoryError, match="row 1"):
        Trajectory.from_records([tr.to_records()[0], ["x"] * 13])
    with pytest.raises(ValueError, match="points_xy"):
        trajectory_from_path(np.array([[0.0, math.nan]]), MODEL, start_theta=0.0)


@settings(max_examples=30, deadline=None)
@given(pts=paths, frac=st.floats(0.0, 1.0))
@example(pts=np.array([[0.0, 0.0], [0.0, 6.0]]), frac=5.96e-08)  # barely into a point turn
def test_stop_ramps_down_within_a_max(pts, frac):
    tr = trajectory_from_path(pts, MODEL, start_theta=0.0)
    t_stop = tr.t_start + frac * tr.duration
    v0, w0 = tr.sample(t_stop)[3:]
    stopped = tr.insert_stop(t_stop, MODEL)
    t, s = dense(stopped)
    before = t <= t_stop
    assert np.abs(s[before] - tr.samples(t[before])).max() < 1e-9  # the past is unchanged
    after = ~before
    dist = np.hypot(*np.diff(s[after, :2], axis=0).T).sum()
    assert dist <= v0 * v0 / (2 * LIM.a_max) + 1e-9
    # during a point turn (v = 0) the stop ramps ω down at γ_max instead
    assert stopped.t_end - t_stop <= max(v0 / LIM.a_max, abs(w0) / LIM.gamma_max) + 1e-9
    assert np.all(np.abs(np.diff(s[:, 3])) / DT <= LIM.a_max + TOL)
    assert s[-1, 3] == 0.0 and s[-1, 4] == 0.0
    # moving by more than a picometre of stopping distance (or turn) needs a stop row
    if v0 * v0 / (2 * LIM.a_max) > 1e-12 or w0 * w0 / (2 * LIM.gamma_max) > 1e-12:
        assert any(r.kind == "stop" for r in stopped.table)


def test_startup_joins_a_new_path_without_a_jump():
    tr = trajectory_from_path(np.array([[0, 0], [10, 0], [10, 10]], float), MODEL, start_theta=0.0)
    stopped = tr.insert_stop(6.0, MODEL)
    x, y, _ = stopped.end_pose
    joined = stopped.startup(np.array([[x, y], [x, y + 4], [x - 6, y + 8]]), MODEL)
    kinds = [r.kind for r in joined.table]
    assert "stop" in kinds and "startup" in kinds and kinds.index("stop") < kinds.index("startup")
    t, s = dense(joined)
    assert np.all(np.hypot(*np.diff(s[:, :2], axis=0).T) <= LIM.v_max * DT + TOL)
    assert np.all(np.abs(np.diff(s[:, 2])) <= LIM.omega_max * DT + TOL)
    assert np.all(np.abs(np.diff(s[:, 3])) / DT <= LIM.a_max + TOL)
    assert np.all(np.abs(np.diff(s[:, 4])) / DT <= LIM.gamma_max + TOL)
    assert np.allclose(joined.end_pose[:2], (x - 6, y + 8))
    assert Trajectory.from_json(joined.to_json()) == joined


def test_then_refuses_a_discontinuous_join():
    a = trajectory_from_path(np.array([[0, 0], [1, 0]], float), MODEL, start_theta=0.0)
    b = trajectory_from_path(
        np.array([[1.5, 0], [2, 0]], float), MODEL, start_theta=0.0, t0=a.t_end
    )
    with pytest.raises(TrajectoryError, match="cannot join"):
        a.then(b)


def test_tight_corners_slow_down_or_turn_in_place():
    pts = np.array([[0, 0], [0.4, 0], [0.4, 0.4], [0.0, 0.4], [0.0, 0.8]], float)
    tr = trajectory_from_path(pts, replace(MODEL), start_theta=0.0)
    _, s = dense(tr)
    assert np.all(np.abs(s[:, 4]) <= LIM.omega_max + TOL)
    assert np.allclose(tr.end_pose[:2], (0.0, 0.8))


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 10_000), theta0=st.floats(-math.pi, math.pi))
def test_planned_paths_around_random_obstacles_never_touch_them(seed, theta0):
    from cams.planning import NoPath, astar, edge_costs_from_nodes

    rng = np.random.default_rng(seed)
    res, n = 0.5, 40
    mask = np.zeros((n, n), bool)
    for r, c, rad in zip(
        rng.integers(0, n, 12), rng.integers(0, n, 12), rng.uniform(1, 4, 12), strict=True
    ):
        rr, cc = np.ogrid[:n, :n]
        mask |= (rr - r) ** 2 + (cc - c) ** 2 <= rad**2
    mask[:3, :3] = mask[-3:, -3:] = False
    cost = np.where(mask, np.inf, 1.0)
    try:
        path = astar(edge_costs_from_nodes(cost, corner_cutting=False), (1, 1), (n - 2, n - 2))
    except NoPath:
        return
    pts = path.cells[:, ::-1] * res  # (row, col) -> (x, y)
    forbidden = grid_lookup(mask, res, outside=True)
    tr = trajectory_from_path(pts, MODEL, start_theta=theta0, forbidden_fn=forbidden)
    _, s = dense(tr)
    assert not forbidden(s[:, :2]).any()
    assert np.allclose(s[-1, :2], pts[-1])
