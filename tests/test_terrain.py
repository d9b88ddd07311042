"""Terrain grid, files, generators, roughness, slope and masks against closed forms."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from cams.config.mission import (
    MarsParams,
    Mission,
    MissionFile,
    MissionInfo,
    PlannerSpec,
    TerrainSpec,
    Zone,
)
from cams.config.robot_model import load_robot_model
from cams.world.site import (
    disc_offsets,
    gradient,
    make_site_maps,
    roughness,
    slope,
    within,
    zone_mask,
)
from cams.world.terrain import (
    Terrain,
    TerrainError,
    generate_mars,
    load_terrain,
    terrain_from_mission,
)

REPO = Path(__file__).resolve().parents[1]
ROBOT = load_robot_model(REPO / "robots" / "atrv-mini.toml")


# ---------------------------------------------------------------- grid and files
def test_world_and_cell_conversions():
    t = Terrain(np.zeros((4, 6)), 0.5, origin=(10.0, -2.0))
    assert t.shape == (4, 6) and t.extent == (10.0, -2.0, 12.5, -0.5)
    assert t.world_to_cell(11.0, -1.0) == (2, 2)
    assert t.world_to_cell(11.2, -1.2) == (2, 2)  # nearest sample
    assert t.cell_to_world(3, 5) == (12.5, -0.5)
    rows, cols = t.world_to_cell(np.array([10.0, 12.5]), np.array([-2.0, -0.5]))
    assert rows.tolist() == [0, 3] and cols.tolist() == [0, 5]
    x, y = t.cell_to_world(rows, cols)
    assert x.tolist() == [10.0, 12.5] and y.tolist() == [-2.0, -0.5]
    with pytest.raises(ValueError, match=r"point \(13, -1\) lies off the terrain"):
        t.world_to_cell(13.0, -1.0)
    assert t.world_to_cell(13.0, -9.0, clip=True) == (0, 5)


@pytest.mark.parametrize(
    ("z", "res", "message"),
    [
        (np.zeros(5), 1.0, "expected a 2-D elevation grid, found shape (5,)"),
        (np.zeros((1, 5)), 1.0, "at least 2 x 2"),
        (np.array([[0.0, np.nan], [0.0, 0.0]]), 1.0, "1 NaN or infinite value(s), first at row 0"),
        (np.zeros((3, 3)), 0.0, "resolution: expected metres per cell > 0, found 0.0"),
        (np.zeros((3, 3)), -1.0, "found -1.0"),
    ],
)
def test_bad_grids_are_rejected_clearly(z, res, message):
    with pytest.raises(TerrainError, match=message.replace("(", r"\(").replace(")", r"\)")):
        Terrain(z, res)


def test_loading_npy_and_npz(tmp_path):
    z = np.arange(12.0).reshape(3, 4)
    np.save(tmp_path / "z.npy", z)
    t = load_terrain(tmp_path / "z.npy", resolution=0.25)
    assert np.array_equal(t.elevation, z) and t.resolution == 0.25 and t.origin == (0.0, 0.0)
    with pytest.raises(TerrainError, match=r"z.npy: a .npy file needs the resolution"):
        load_terrain(tmp_path / "z.npy")
    np.savez(tmp_path / "z.npz", elevation=z, resolution=2.0, origin=[5.0, 6.0])
    t = load_terrain(tmp_path / "z.npz")
    assert t.resolution == 2.0 and t.origin == (5.0, 6.0)
    with pytest.raises(TerrainError, match="resolution 1 given, but the file says 2"):
        load_terrain(tmp_path / "z.npz", resolution=1.0)
    np.savez(tmp_path / "bad.npz", elevation=z)
    with pytest.raises(TerrainError, match=r"bad.npz: missing key\(s\) resolution"):
        load_terrain(tmp_path / "bad.npz")
    np.savez(tmp_path / "neg.npz", elevation=z, resolution=-1.0)
    with pytest.raises(TerrainError, match=r"neg.npz: resolution: expected metres per cell > 0"):
        load_terrain(tmp_path / "neg.npz")
    np.save(tmp_path / "nan.npy", np.where(z > 10, np.nan, z))
    with pytest.raises(TerrainError, match=r"nan.npy: elevation: 1 NaN .* row 2, col 3"):
        load_terrain(tmp_path / "nan.npy", resolution=1.0)
    np.save(tmp_path / "cube.npy", np.zeros((2, 2, 2)))
    with pytest.raises(TerrainError, match=r"cube.npy: elevation: expected a 2-D"):
        load_terrain(tmp_path / "cube.npy", resolution=1.0)
    (tmp_path / "junk.npy").write_text("not numpy")
    with pytest.raises(TerrainError, match="junk.npy: not a readable numpy file"):
        load_terrain(tmp_path / "junk.npy", resolution=1.0)
    with pytest.raises(TerrainError, match="file not found"):
        load_terrain(tmp_path / "missing.npz")


# ---------------------------------------------------------------- generators
def _mission(terrain: TerrainSpec, seed: int = 0, tmp_path: Path | None = None) -> Mission:
    info = MissionInfo(id="t", seed=seed)
    file = MissionFile(mission=info, terrain=terrain, robots=[], tasks=[])
    return Mission(
        path=(tmp_path or REPO) / "m.toml",
        file=file,
        models={},
        alliance={},
        extent=(0.0, 0.0, 1.0, 1.0),
    )


def test_mars_generator_is_seeded_and_has_craters_and_boulders():
    params = MarsParams(
        relief=1.0,
        craters=3,
        crater_radius=(3.0, 5.0),
        crater_depth=0.3,
        boulders=20,
        boulder_radius=(0.3, 0.6),
        boulder_height=0.5,
    )
    a = generate_mars((80, 96), 0.5, params, seed=11)
    b = generate_mars((80, 96), 0.5, params, seed=11)
    c = generate_mars((80, 96), 0.5, params, seed=12)
    assert a.shape == (80, 96) and np.array_equal(a.elevation, b.elevation)
    assert not np.array_equal(a.elevation, c.elevation)
    plain = generate_mars((80, 96), 0.5, MarsParams(relief=1.0, craters=0, boulders=0), seed=11)
    assert np.ptp(plain.elevation) == pytest.approx(1.0)
    features = a.elevation - plain.elevation  # same seed: same relief, features on top
    assert features.min() < -0.5 and features.max() > 0.2
    spec = TerrainSpec(generator="mars", size=(80, 96), resolution=0.5, mars=params)
    assert np.array_equal(terrain_from_mission(_mission(spec, seed=11)).elevation, a.elevation)
    flat = terrain_from_mission(
        _mission(TerrainSpec(generator="flat", size=(5, 7), resolution=2.0, origin=(1.0, 2.0)))
    )
    assert flat.shape == (5, 7) and not flat.elevation.any() and flat.origin == (1.0, 2.0)


def test_terrain_from_a_mission_file(tmp_path):
    np.savez(tmp_path / "site.npz", elevation=np.ones((6, 5)), resolution=0.5)
    t = terrain_from_mission(_mission(TerrainSpec(file="site.npz"), tmp_path=tmp_path))
    assert t.shape == (6, 5) and t.resolution == 0.5


# ---------------------------------------------------------------- roughness and slope
def _brute_roughness(z: np.ndarray, radius_cells: float, method: str) -> np.ndarray:
    """Per-cell least squares over the truncated disc: the oracle of the moment filters."""
    dy, dx = disc_offsets(max(radius_cells, np.sqrt(2.0)))
    out = np.empty_like(z)
    for r in range(z.shape[0]):
        for c in range(z.shape[1]):
            rr, cc = r + dy, c + dx
            ok = (rr >= 0) & (rr < z.shape[0]) & (cc >= 0) & (cc < z.shape[1])
            vals = z[rr[ok], cc[ok]]
            if method == "variance":
                out[r, c] = vals.std()
            else:
                a = np.column_stack([np.ones(ok.sum()), dx[ok], dy[ok]])
                resid = vals - a @ np.linalg.lstsq(a, vals, rcond=None)[0]
                out[r, c] = np.sqrt(np.mean(resid**2))
    return out


@pytest.mark.parametrize("radius", [0.3, 1.0, 2.6])
@pytest.mark.parametrize("method", ["plane_residual", "variance"])
def test_roughness_equals_per_cell_least_squares(radius, method):
    rng = np.random.default_rng(4)
    t = Terrain(rng.normal(size=(17, 23)) + np.linspace(0, 5, 23), 0.5)
    expected = _brute_roughness(t.elevation, radius / 0.5, method)
    assert np.allclose(roughness(t, radius, method), expected, rtol=1e-9, atol=1e-12)


def test_large_discs_use_the_fft_and_agree():
    rng = np.random.default_rng(5)
    t = Terrain(rng.normal(size=(30, 34)), 1.0)
    expected = _brute_roughness(t.elevation, 7.0, "plane_residual")
    assert np.allclose(roughness(t, 7.0), expected, rtol=1e-8, atol=1e-10)


def test_tilted_plane_has_zero_roughness_but_raw_variance_sees_the_slope():
    rows, cols = np.mgrid[0:40, 0:50]
    t = Terrain(3.0 + 0.3 * cols - 0.2 * rows, 0.5)
    assert np.abs(roughness(t, 1.5)).max() < 1e-9
    assert roughness(t, 1.5, "variance").min() > 0.1
    with pytest.raises(ValueError, match="roughness method"):
        roughness(t, 1.0, "median")


def test_bowl_slopes_point_outwards():
    res = 0.5
    rows, cols = np.mgrid[0:41, 0:41]
    x, y = (cols - 20) * res, (rows - 20) * res
    t = Terrain(0.1 * (x**2 + y**2), res)
    dz_dx, dz_dy = gradient(t)
    inner = (slice(1, -1), slice(1, -1))
    assert np.array_equal(np.sign(dz_dx[inner]), np.sign(x[inner]))
    assert np.array_equal(np.sign(dz_dy[inner]), np.sign(y[inner]))
    assert np.allclose(dz_dx[inner], 0.2 * x[inner]) and np.allclose(dz_dy[inner], 0.2 * y[inner])
    assert np.allclose(slope(t)[inner], 0.2 * np.hypot(x, y)[inner])


# ---------------------------------------------------------------- masks
@pytest.mark.parametrize("tau", [0.0, 0.4, 1.3, 2.0, 9.0])
def test_growth_by_tau_reaches_exactly_tau(tau):
    res = 0.5
    mask = np.zeros((60, 60), bool)
    mask[30, 31] = mask[10, 12] = True
    grown = within(mask, tau, res)
    rows, cols = np.mgrid[0:60, 0:60]
    dist = np.minimum(np.hypot(rows - 30, cols - 31), np.hypot(rows - 10, cols - 12)) * res
    assert np.array_equal(grown, dist <= tau + 1e-9)


def test_circle_and_polygon_grow_by_epsilon():
    t = Terrain(np.zeros((81, 81)), 0.25)  # 20 m square
    x, y = t.cell_to_world(*np.mgrid[0:81, 0:81])
    circle = Zone(id="c", shape="circle", center=(5.0, 5.0), radius=2.0)
    d = np.hypot(x - 5.0, y - 5.0)
    assert np.array_equal(zone_mask(t, [circle]), d <= 2.0 + 1e-9)
    assert np.array_equal(zone_mask(t, [circle], grow=0.6), d <= 2.6 + 1e-9)
    # An L-shaped (concave) polygon, grown by 0.5 m.
    ell = Zone(
        id="l",
        shape="polygon",
        points=[(10.0, 10.0), (18.0, 10.0), (18.0, 12.0), (12.0, 12.0), (12.0, 18.0), (10.0, 18.0)],
    )
    plain, grown = zone_mask(t, [ell]), zone_mask(t, [ell], grow=0.5)
    at = t.world_to_cell
    assert plain[at(11.0, 17.0)] and plain[at(17.0, 11.0)] and not plain[at(15.0, 15.0)]
    assert grown[at(18.5, 11.0)] and not grown[at(18.75, 11.0)]
    assert grown[at(12.5, 15.0)] and not grown[at(12.75, 15.0)]
    assert grown[at(18.25, 12.25)] and not grown[at(18.5, 12.5)]  # rounded corner
    both = zone_mask(t, [circle, ell], grow=0.5)
    assert np.array_equal(both, zone_mask(t, [circle], 0.5) | grown)


def test_site_maps_combine_the_masks():
    t = generate_mars((64, 64), 0.5, MarsParams(relief=0.6, craters=2, boulders=8), seed=7)
    planner = PlannerSpec(epsilon=0.5, tau=0.3, delta=1.5)
    mines = [Zone(id="m", shape="circle", center=(16.0, 16.0), radius=3.0)]
    rock = [Zone(id="r", shape="circle", center=(22.0, 8.0), radius=1.0)]
    prior = make_site_maps(t, ROBOT, planner, mines, rock, include_hidden=False)
    true = make_site_maps(t, ROBOT, planner, mines, rock, include_hidden=True)
    assert np.array_equal(prior.prohibited, zone_mask(t, mines, 0.5))
    assert np.array_equal(prior.hidden, zone_mask(t, rock, 0.5))
    assert np.array_equal(true.forbidden, prior.forbidden | prior.hidden)
    assert not (prior.forbidden & prior.hidden & ~prior.challenging & ~prior.prohibited).any()
    assert np.array_equal(prior.slow_zone, within(prior.prohibited, 1.5, 0.5) & ~prior.prohibited)
    assert prior.at(prior.prohibited, 16.0, 16.0) and prior.at(prior.slow_zone, 16.0, 20.2)
    phi = roughness(t, ROBOT.geometry.footprint_radius)
    hard = (slope(t) > ROBOT.limits.max_slope) | (phi > ROBOT.limits.max_roughness)
    assert hard.any() and np.array_equal(prior.challenging, within(hard, 0.3, 0.5))
    assert np.array_equal(prior.rough_patch, phi > 0.5 * ROBOT.limits.max_roughness)
