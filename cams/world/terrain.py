"""The site's elevation grid (DESIGN §3): the grid, terrain files and generators.

Grid convention (as in :mod:`cams.config.mission`): elevation sample (row, col) lies at
``(origin_x + col * resolution, origin_y + row * resolution)``; rows grow with
+y and columns with +x. What a robot sees of the grid (roughness, slope, masks)
is in :mod:`cams.world.site`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from cams.config.geotiff import is_geotiff, read_dem
from cams.config.mission import MarsParams, Mission
from cams.config.terrain_file import TerrainFileError, read_terrain_file


class TerrainError(ValueError):
    """An elevation grid or terrain file that cannot be used, saying where and why."""


# ---------------------------------------------------------------- the grid
@dataclass(frozen=True, eq=False)
class Terrain:
    """Elevation z (m) on a regular grid of ``resolution`` metres; sample (0, 0) at ``origin``.

    ``nodata`` marks the samples a surveyed DEM has no elevation for (their
    ``elevation`` is filled from the nearest known sample); the site maps forbid
    them as prohibited space (:func:`cams.world.site.make_site_maps`).
    """

    elevation: np.ndarray
    resolution: float
    origin: tuple[float, float] = (0.0, 0.0)
    nodata: np.ndarray | None = None

    def __post_init__(self) -> None:
        z = np.asarray(self.elevation)
        _check_elevation(z, "elevation")
        res = float(self.resolution)
        if not (math.isfinite(res) and res > 0):
            raise TerrainError(f"resolution: expected metres per cell > 0, found {res!r}")
        x0, y0 = (float(v) for v in self.origin)
        if not (math.isfinite(x0) and math.isfinite(y0)):
            raise TerrainError(f"origin: expected finite (x, y), found {self.origin!r}")
        z = np.array(z, dtype=np.float64, order="C")  # a private, read-only copy
        z.flags.writeable = False
        if self.nodata is not None:
            mask = np.array(self.nodata, dtype=bool, order="C")
            if mask.shape != z.shape:
                raise TerrainError(
                    f"nodata: expected a mask of shape {z.shape}, found {mask.shape}"
                )
            mask.flags.writeable = False
            object.__setattr__(self, "nodata", mask if mask.any() else None)
        object.__setattr__(self, "elevation", z)
        object.__setattr__(self, "resolution", res)
        object.__setattr__(self, "origin", (x0, y0))

    @property
    def shape(self) -> tuple[int, int]:
        """(rows, cols) of the grid."""
        return self.elevation.shape  # type: ignore[return-value]

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """(xmin, ymin, xmax, ymax) covered by the samples, as ``Mission.extent``."""
        rows, cols = self.shape
        x0, y0 = self.origin
        return (x0, y0, x0 + (cols - 1) * self.resolution, y0 + (rows - 1) * self.resolution)

    def world_to_cell(self, x, y, *, clip: bool = False):
        """Nearest sample (row, col) of world point(s); off-grid raises unless ``clip``.

        Works on scalars (returns ints) and arrays (returns int arrays).
        """
        xa, ya = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
        col = np.floor((xa - self.origin[0]) / self.resolution + 0.5)
        row = np.floor((ya - self.origin[1]) / self.resolution + 0.5)
        rows, cols = self.shape
        if clip:
            row, col = np.clip(row, 0, rows - 1), np.clip(col, 0, cols - 1)
        else:
            off = ~((row >= 0) & (row < rows) & (col >= 0) & (col < cols))
            if np.any(off):
                i = np.flatnonzero(off)[0] if off.ndim else 0
                px = np.broadcast_to(xa, off.shape).flat[i]
                py = np.broadcast_to(ya, off.shape).flat[i]
                x0, y0, x1, y1 = self.extent
                raise ValueError(
                    f"point ({px:g}, {py:g}) lies off the terrain "
                    f"(x in [{x0:g}, {x1:g}], y in [{y0:g}, {y1:g}])"
                )
        if row.ndim == 0:
            return int(row), int(col)
        return row.astype(np.int64), col.astype(np.int64)

    def cell_to_world(self, row, col):
        """World (x, y) of sample(s) (row, col); scalars or arrays."""
        x = self.origin[0] + np.asarray(col, dtype=float) * self.resolution
        y = self.origin[1] + np.asarray(row, dtype=float) * self.resolution
        if x.ndim == 0:
            return float(x), float(y)
        return x, y


def _check_elevation(z: np.ndarray, where: str) -> None:
    if z.ndim != 2:
        raise TerrainError(f"{where}: expected a 2-D elevation grid, found shape {z.shape}")
    if min(z.shape) < 2:
        raise TerrainError(f"{where}: expected at least 2 x 2 samples, found shape {z.shape}")
    if not np.issubdtype(z.dtype, np.number) or np.iscomplexobj(z):
        raise TerrainError(f"{where}: expected real numbers, found dtype {z.dtype}")
    bad = ~np.isfinite(z)
    if bad.any():
        r, c = np.argwhere(bad)[0]
        raise TerrainError(
            f"{where}: {int(bad.sum())} NaN or infinite value(s), first at row {r}, col {c}"
        )


class CellLookup:
    """The cell of a world point (nearest sample, clipped) in plain floats, for hot loops."""

    def __init__(self, t: Terrain):
        self.x0, self.y0 = t.origin
        self.res = t.resolution
        self.rows, self.cols = t.shape

    def cell(self, x: float, y: float) -> tuple[int, int]:
        """(row, col) of the sample nearest to (x, y), clipped to the grid."""
        col = min(max(int(math.floor((x - self.x0) / self.res + 0.5)), 0), self.cols - 1)
        row = min(max(int(math.floor((y - self.y0) / self.res + 0.5)), 0), self.rows - 1)
        return row, col


def load_terrain(
    path: str | Path, resolution: float | None = None, origin: tuple[float, float] | None = None
) -> Terrain:
    """Read ``.npy`` (``resolution`` given) or ``.npz`` (``elevation``, ``resolution``, ``origin``).

    Arguments given here win over the ``.npz`` keys only when the file lacks them;
    a conflicting resolution is an error rather than a silent choice.
    """
    path = Path(path)
    try:
        found = read_terrain_file(path)
    except TerrainFileError as exc:
        raise TerrainError(f"{path}: {exc}") from None
    z, file_res, file_origin = found.elevation, found.resolution, found.origin
    if file_res is not None and resolution is not None and not math.isclose(file_res, resolution):
        raise TerrainError(
            f"{path}: resolution {resolution:g} given, but the file says {file_res:g}"
        )
    res = file_res if file_res is not None else resolution
    if res is None:
        raise TerrainError(f"{path}: a .npy file needs the resolution (m per cell) given")
    try:
        return Terrain(z, res, origin or file_origin or (0.0, 0.0))
    except TerrainError as exc:
        raise TerrainError(f"{path}: {exc}") from None


def load_dem(path: str | Path, band: int = 1, nodata: float | None = None, *, crs: bool) -> Terrain:
    """A GeoTIFF DEM's band as a terrain (:mod:`cams.config.geotiff`).

    With ``crs`` sample (0, 0) lies at its CRS coordinates, else at (0, 0) (the
    ``local`` frame). No-data samples take the elevation of the nearest known
    one and are marked in ``Terrain.nodata``.
    """
    from scipy import ndimage

    path = Path(path)
    try:
        z, missing, header = read_dem(path, band, nodata)
    except TerrainFileError as exc:
        raise TerrainError(f"{path}: {exc}") from None
    if missing.any():
        nearest = ndimage.distance_transform_edt(
            missing, return_distances=False, return_indices=True
        )
        z = z[tuple(nearest)]
    origin = header.corner if crs else (0.0, 0.0)
    return Terrain(z, header.resolution, origin, nodata=missing)


# ---------------------------------------------------------------- generators
def generate_flat(
    size: tuple[int, int], resolution: float, origin: tuple[float, float] = (0.0, 0.0)
) -> Terrain:
    """Level ground at z = 0."""
    return Terrain(np.zeros(size), resolution, origin)


def generate_mars(
    size: tuple[int, int],
    resolution: float,
    params: MarsParams,
    seed: int,
    origin: tuple[float, float] = (0.0, 0.0),
) -> Terrain:
    """Seeded Mars-like relief: fractal ground, craters (bowl and rim) and boulders.

    Sizes in ``params`` are metres; the grid is ``size`` cells. The same seed gives
    the same array. The fractal relief (:func:`fractal_relief`) spans
    ``params.relief`` metres from its lowest to its highest point.
    """
    rng = np.random.default_rng(seed)
    rows, cols = size
    z = params.relief * fractal_relief(size, params.hurst, rng)
    x_span, y_span = (cols - 1) * resolution, (rows - 1) * resolution
    for _ in range(params.craters):
        radius = rng.uniform(*params.crater_radius)
        cx, cy = rng.uniform(0, x_span), rng.uniform(0, y_span)
        _add_feature(
            z,
            resolution,
            cx,
            cy,
            2.0 * radius,
            lambda r, radius=radius: _crater(r, radius, params.crater_depth * radius),
        )
    for _ in range(params.boulders):
        radius = rng.uniform(*params.boulder_radius)
        height = params.boulder_height * rng.uniform(0.5, 1.0)
        cx, cy = rng.uniform(0, x_span), rng.uniform(0, y_span)
        _add_feature(
            z,
            resolution,
            cx,
            cy,
            radius,
            lambda r, radius=radius, height=height: (
                height * np.sqrt(np.clip(1.0 - (r / radius) ** 2, 0.0, None))
            ),
        )
    return Terrain(z, resolution, origin)


def fractal_relief(
    size: tuple[int, int], hurst: float, rng: np.random.Generator | int
) -> np.ndarray:
    """Random smooth field in [0, 1]: spectral synthesis with amplitude ∝ f^-(hurst + 1).

    Also the random smooth cost fields of the planner tests and benchmarks.
    """
    rng = np.random.default_rng(rng)
    fy = np.fft.fftfreq(size[0])[:, None]
    fx = np.fft.rfftfreq(size[1])[None, :]
    f = np.hypot(fx, fy)
    f[0, 0] = np.inf
    z = np.fft.irfft2(np.fft.rfft2(rng.standard_normal(size)) * f ** -(hurst + 1.0), s=size)
    z -= z.min()
    span = z.max()
    return z / span if span > 0 else z


def _crater(r: np.ndarray, radius: float, depth: float) -> np.ndarray:
    """Parabolic bowl of ``depth`` inside ``radius``, then a rim of depth/4 decaying outside."""
    rim = 0.25 * depth
    inside = rim - depth * (1.0 - (r / radius) ** 2)
    outside = rim * np.exp(-(((r - radius) / (0.35 * radius)) ** 2))
    return np.where(r < radius, inside, outside)


def _add_feature(z: np.ndarray, res: float, cx: float, cy: float, reach: float, profile) -> None:
    """Add ``profile(distance)`` to z within ``reach`` metres of (cx, cy) (grid-local metres)."""
    r0, r1 = max(0, int((cy - reach) / res)), min(z.shape[0], int((cy + reach) / res) + 2)
    c0, c1 = max(0, int((cx - reach) / res)), min(z.shape[1], int((cx + reach) / res) + 2)
    if r0 >= r1 or c0 >= c1:
        return
    yy = np.arange(r0, r1)[:, None] * res - cy
    xx = np.arange(c0, c1)[None, :] * res - cx
    z[r0:r1, c0:c1] += profile(np.hypot(xx, yy))


def terrain_from_mission(mission: Mission) -> Terrain:
    """The mission's terrain: its generator seeded by the mission seed, or its file.

    For a file, a non-default mission ``origin`` overrides the file's own.
    """
    t = mission.file.terrain
    origin = (float(t.origin[0]), float(t.origin[1]))
    if t.file is not None:
        path = mission.terrain_file()
        assert path is not None
        if is_geotiff(path):
            return load_dem(path, t.band, t.nodata, crs=t.frame == "crs")
        return load_terrain(path, t.resolution, origin if origin != (0.0, 0.0) else None)
    assert t.resolution is not None
    size = (int(t.size[0]), int(t.size[1]))
    if t.generator == "flat":
        return generate_flat(size, t.resolution, origin)
    return generate_mars(size, t.resolution, t.mars, mission.file.mission.seed, origin)
