"""The range sensor against a brute-force oracle: every hidden cell in range and view, once."""

import math
from types import SimpleNamespace

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from cams.config.robot_model import Sensor
from cams.world.sensing import RangeSensor

SIZE, RES = 40, 0.5


def world(seed):
    """Prior and true maps of a 40 x 40 grid whose hidden cells the prior map lacks."""
    rng = np.random.default_rng(seed)
    hidden = rng.random((SIZE, SIZE)) < 0.2
    forbidden = rng.random((SIZE, SIZE)) < 0.05  # known already: never reported
    terrain = SimpleNamespace(cell_to_world=lambda r, c: (np.asarray(c) * RES, np.asarray(r) * RES))
    truth = SimpleNamespace(hidden=hidden, terrain=terrain)
    return SimpleNamespace(forbidden=forbidden), truth


def seen_by_oracle(unreported, pose, rng, fov_deg):
    x, y, th = pose
    out = set()
    for r, c in unreported:
        dx, dy = c * RES - x, r * RES - y
        off = abs(math.remainder(math.atan2(dy, dx) - th, math.tau))
        if math.hypot(dx, dy) <= rng and off <= math.radians(fov_deg) / 2 + 1e-12:
            out.add((r, c))
    return out


pose = st.tuples(st.floats(-5, 25), st.floats(-5, 25), st.floats(-10, 10, allow_nan=False))


@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 2**16),
    rng=st.floats(0.5, 8.0),
    fov=st.floats(10.0, 360.0),
    poses=st.lists(pose, min_size=1, max_size=6),
    repeat=st.booleans(),
)
def test_each_hidden_cell_in_range_and_view_is_reported_once(seed, rng, fov, poses, repeat):
    prior, truth = world(seed)
    sensor = RangeSensor(Sensor(range=rng, fov_deg=fov), prior, truth)
    unreported = {tuple(c) for c in np.argwhere(truth.hidden & ~prior.forbidden)}
    if repeat:  # standing still between looks
        poses = [p for p in poses for _ in range(2)]
    for p in poses:
        got = {tuple(c) for c in sensor.sense(p)}
        assert got == seen_by_oracle(unreported, p, rng, fov)
        unreported -= got
