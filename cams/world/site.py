"""What a robot model sees of the terrain (DESIGN §3): roughness, slope, masks, site maps.

Everything works on whole grids with vectorised moment filters
(``scipy.ndimage`` / FFT) and distance transforms, never a per-cell Python loop.
Consumers of :class:`SiteMaps` (navigation, simulation, runtime) should build it
once per robot model with :func:`site_maps` and look values up with
:meth:`SiteMaps.at`.
"""

from __future__ import annotations

import functools
import hashlib
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy import ndimage, spatial

from cams.config.mission import Mission, PlannerSpec, Zone
from cams.config.robot_model import RobotModel
from cams.world.terrain import CellLookup, Terrain, terrain_from_mission

ROUGHNESS_METHODS = ("plane_residual", "variance")
_DIRECT_KERNEL_MAX = 121  # taps; larger disc kernels go through the FFT


# ---------------------------------------------------------------- roughness and slope
def disc_offsets(radius_cells: float) -> tuple[np.ndarray, np.ndarray]:
    """(dy, dx) offsets of the samples within ``radius_cells`` of the centre, centre included."""
    n = int(math.floor(radius_cells + 1e-9))
    dy, dx = np.mgrid[-n : n + 1, -n : n + 1]
    inside = dx * dx + dy * dy <= radius_cells * radius_cells + 1e-9
    return dy[inside], dx[inside]


def _disc_kernel(radius_cells: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Disc indicator K and the moment kernels K·dx, K·dy (disc at least the 3 × 3 block)."""
    dy, dx = disc_offsets(max(radius_cells, math.sqrt(2.0)))
    n = int(np.abs(dx).max())
    k = np.zeros((2 * n + 1, 2 * n + 1))
    k[dy + n, dx + n] = 1.0
    yy, xx = np.mgrid[-n : n + 1, -n : n + 1].astype(float)
    return k, k * xx, k * yy


def _correlate(a: np.ndarray, kernel: np.ndarray) -> np.ndarray:
    """Σ over the window of kernel × a, zero outside the grid (truncated discs at borders)."""
    if kernel.size <= _DIRECT_KERNEL_MAX:
        return ndimage.correlate(a, kernel, mode="constant", cval=0.0)
    from scipy import signal  # a second of imports, for large kernels only

    return signal.fftconvolve(a, kernel[::-1, ::-1], mode="same")


def roughness(terrain: Terrain, radius: float, method: str = "plane_residual") -> np.ndarray:
    """Roughness φ over the disc of ``radius`` metres around every sample.

    ``plane_residual`` (default): standard deviation of z about the least-squares
    plane of the disc, so a tilted plane scores 0 and only relief the robot's
    body must ride over counts. ``variance``: the paper's raw variance of z over
    the disc (it also counts plain slope). At borders the disc is truncated.
    """
    if method not in ROUGHNESS_METHODS:
        raise ValueError(f"roughness method: expected one of {ROUGHNESS_METHODS}, found {method!r}")
    if not radius > 0:
        raise ValueError(f"roughness radius: expected metres > 0, found {radius!r}")
    k, kx, ky = _disc_kernel(radius / terrain.resolution)
    z = terrain.elevation
    out = np.empty_like(z)
    if method == "variance":
        (n,), regions = _disc_moments(z.shape, [k])
        z = z - z.mean()  # less cancellation; the variance is blind to the shift
        sz, szz = _correlate(z, k), _correlate(z * z, k)
        for grid, small in regions:
            mean = sz[grid] / n[small]
            out[grid] = szz[grid] / n[small] - mean * mean
        return np.sqrt(np.clip(out, 0.0, None, out=out), out=out)
    # Least squares z ≈ a + b·dx + c·dy over each (truncated) disc: the residual sum of
    # squares is Σz² − sᵀ M⁻¹ s with s = (Σz, Σdx·z, Σdy·z) and M the moment matrix of
    # the disc's offsets [[n, Σx, Σy], [Σx, Σx², Σxy], [Σy, Σxy, Σy²]].
    moments, regions = _disc_moments(z.shape, [k, kx, ky, kx * kx, kx * ky, ky * ky])
    n, inv = moments[0], _inverse_3x3(*moments)
    i00, i01, i02, i11, i12, i22 = inv
    z = _detrended(z)
    sz, sxz, syz, szz = (_correlate(w, m) for w, m in ((z, k), (z, kx), (z, ky), (z * z, k)))
    for grid, small in regions:
        a, b, c = sz[grid], sxz[grid], syz[grid]
        fit = (
            a * (i00[small] * a + 2.0 * (i01[small] * b + i02[small] * c))
            + b * (i11[small] * b + 2.0 * i12[small] * c)
            + c * i22[small] * c
        )
        out[grid] = (szz[grid] - fit) / n[small]
    return np.sqrt(np.clip(out, 0.0, None, out=out), out=out)


def _disc_moments(shape: tuple[int, int], kernels: list[np.ndarray]):
    """Σ kernel over the in-grid part of the disc of every cell, as small tables.

    Only cells within a disc radius of a border see a truncated disc, so the sums
    live on a small grid with a single interior row and column. Returns the
    tables and the regions: (slices of the real grid, index of the table that
    broadcasts over them), so no full-grid filter of the moments is ever run.
    """
    half = kernels[0].shape[0] // 2
    axes = []
    for size in shape:
        small = 2 * half + 1
        if size < small:
            axes.append((size, [(slice(0, size), np.arange(size))]))
        else:
            axes.append(
                (
                    small,
                    [
                        (slice(0, half), np.arange(half)),
                        (slice(half, size - half), np.array([half])),
                        (slice(size - half, size), np.arange(small - half, small)),
                    ],
                )
            )
    (rows, row_parts), (cols, col_parts) = axes
    ones = np.ones((rows, cols))
    tables = [_correlate(ones, m) for m in kernels]
    regions = [((rs, cs), np.ix_(ri, ci)) for rs, ri in row_parts for cs, ci in col_parts]
    return tables, regions


def _inverse_3x3(n, sx, sy, sxx, sxy, syy):
    """Entries (00, 01, 02, 11, 12, 22) of the inverse of the symmetric moment matrix."""
    c00 = sxx * syy - sxy * sxy
    c01 = sy * sxy - sx * syy
    c02 = sx * sxy - sy * sxx
    c11 = n * syy - sy * sy
    c12 = sx * sy - n * sxy
    c22 = n * sxx - sx * sx
    det = n * c00 + sx * c01 + sy * c02
    return c00 / det, c01 / det, c02 / det, c11 / det, c12 / det, c22 / det


def _detrended(z: np.ndarray) -> np.ndarray:
    """Elevation minus its global least-squares plane: same local residuals, less cancellation."""
    rows, cols = z.shape
    r = np.arange(rows, dtype=float) - (rows - 1) / 2
    c = np.arange(cols, dtype=float) - (cols - 1) / 2
    br = (z.sum(axis=1) @ r) / (cols * (r @ r))
    bc = (z.sum(axis=0) @ c) / (rows * (c @ c))
    return z - z.mean() - br * r[:, None] - bc * c[None, :]


def gradient(terrain: Terrain) -> tuple[np.ndarray, np.ndarray]:
    """(∂z/∂x, ∂z/∂y) by central differences (one-sided at borders)."""
    dz_dy, dz_dx = np.gradient(terrain.elevation, terrain.resolution)
    return dz_dx, dz_dy


class Incline:
    """Rise over run along a heading at a point: the slope a body rolls up (> 0) or down."""

    def __init__(self, terrain: Terrain):
        dz_dx, dz_dy = gradient(terrain)
        self.dz_dx, self.dz_dy = dz_dx.tolist(), dz_dy.tolist()  # plain floats: hot loops
        self.grid = CellLookup(terrain)

    def __call__(self, x: float, y: float, theta: float) -> float:
        """The slope at the nearest sample to (x, y), along heading ``theta``."""
        r, c = self.grid.cell(x, y)
        return self.dz_dx[r][c] * math.cos(theta) + self.dz_dy[r][c] * math.sin(theta)


def slope(terrain: Terrain) -> np.ndarray:
    """Magnitude of the gradient, rise over run: compared with ``limits.max_slope``."""
    dz_dx, dz_dy = gradient(terrain)
    return np.hypot(dz_dx, dz_dy)


def challenging(phi: np.ndarray, slope_: np.ndarray, model: RobotModel) -> np.ndarray:
    """Terrain beyond the robot: slope above ``max_slope`` or roughness above ``max_roughness``."""
    return (slope_ > model.limits.max_slope) | (phi > model.limits.max_roughness)


def within(mask: np.ndarray, distance: float, resolution: float) -> np.ndarray:
    """Samples within ``distance`` metres (centre to centre) of a True sample, mask included.

    Works on the bounding box of the mask grown by the distance only, with a
    dilation for small discs and an exact distance transform for large ones.
    """
    radius = distance / resolution
    hits = np.argwhere(mask.any(axis=1)), np.argwhere(mask.any(axis=0))
    if radius < 1.0 or not len(hits[0]) or mask.all():
        return mask.copy()
    reach = int(math.floor(radius + 1e-9))
    box = tuple(slice(max(int(h[0, 0]) - reach, 0), int(h[-1, 0]) + reach + 1) for h in hits)
    part = mask[box]
    if radius <= 3:  # at most 29 taps: dilation beats a distance transform
        dy, dx = disc_offsets(radius)
        footprint = np.zeros((2 * reach + 1, 2 * reach + 1), bool)
        footprint[dy + reach, dx + reach] = True
        grown = ndimage.binary_dilation(part, structure=footprint)
    else:
        grown = ndimage.distance_transform_edt(~part) <= radius + 1e-9
    out = mask.copy()
    out[box] = grown
    return out


# ---------------------------------------------------------------- zones
def zone_mask(terrain: Terrain, zones: Sequence[Zone], grow: float = 0.0) -> np.ndarray:
    """Samples inside any zone (circle or polygon, world metres) or within ``grow`` m of it."""
    mask = np.zeros(terrain.shape, dtype=bool)
    for zone in zones:
        if zone.shape == "circle":
            assert zone.center is not None and zone.radius is not None
            cx, cy = zone.center[0], zone.center[1]
            reach = zone.radius + grow
            window = _window(terrain, cx - reach, cy - reach, cx + reach, cy + reach)
            if window is None:
                continue
            sl, xx, yy = window
            mask[sl] |= np.hypot(xx - cx, yy - cy) <= reach + 1e-9
        else:
            assert zone.points is not None
            pts = np.asarray(zone.points, dtype=float)
            lo, hi = pts.min(axis=0) - grow, pts.max(axis=0) + grow
            window = _window(terrain, lo[0], lo[1], hi[0], hi[1])
            if window is None:
                continue
            sl, xx, yy = window
            mask[sl] |= _polygon_near(pts, xx, yy, grow)
    return mask


def _window(terrain: Terrain, x0: float, y0: float, x1: float, y1: float):
    """The grid slice covering a world box and the (x, y) of its samples, or None if off-grid."""
    rows, cols = terrain.shape
    ox, oy = terrain.origin
    res = terrain.resolution
    c0, c1 = max(0, math.floor((x0 - ox) / res)), min(cols, math.ceil((x1 - ox) / res) + 1)
    r0, r1 = max(0, math.floor((y0 - oy) / res)), min(rows, math.ceil((y1 - oy) / res) + 1)
    if r0 >= r1 or c0 >= c1:
        return None
    xx = ox + np.arange(c0, c1)[None, :] * res
    yy = oy + np.arange(r0, r1)[:, None] * res
    return (slice(r0, r1), slice(c0, c1)), xx, yy


def _polygon_near(pts: np.ndarray, xx: np.ndarray, yy: np.ndarray, grow: float) -> np.ndarray:
    """Inside the polygon (even-odd rule) or within ``grow`` of its boundary."""
    xx, yy = np.broadcast_arrays(xx, yy)
    inside = np.zeros(xx.shape, dtype=bool)
    near = np.full(xx.shape, np.inf)
    for (ax, ay), (bx, by) in zip(pts, np.roll(pts, -1, axis=0), strict=True):
        crosses = (ay > yy) != (by > yy)
        with np.errstate(divide="ignore", invalid="ignore"):
            x_cross = ax + (yy - ay) * (bx - ax) / (by - ay)
        inside ^= crosses & (xx < x_cross)
        ex, ey = bx - ax, by - ay
        length2 = ex * ex + ey * ey
        t = np.clip(((xx - ax) * ex + (yy - ay) * ey) / length2, 0.0, 1.0) if length2 else 0.0
        near = np.minimum(near, np.hypot(xx - ax - t * ex, yy - ay - t * ey))
    return inside | (near <= grow + 1e-9)


# ---------------------------------------------------------------- the site, per robot model
@dataclass(frozen=True, eq=False)
class SiteMaps:
    """Everything a robot model needs to know about the site, as (H, W) grids.

    ``challenging`` is grown by τ, ``prohibited`` and ``hidden`` by ε. ``forbidden``
    is what the planner never enters: challenging | prohibited, plus hidden when
    the maps are the true world (``include_hidden``); so
    ``true.forbidden == prior.forbidden | prior.hidden``. ``slow_zone`` is the
    free space within δ of the grown prohibited space (speed capped at v_I);
    ``rough_patch`` is where roughness exceeds ``safety.rough_patch`` ×
    ``max_roughness`` (turn rate capped at ω_I).
    """

    terrain: Terrain
    roughness: np.ndarray
    slope: np.ndarray
    challenging: np.ndarray
    prohibited: np.ndarray
    hidden: np.ndarray
    forbidden: np.ndarray
    slow_zone: np.ndarray
    rough_patch: np.ndarray
    include_hidden: bool

    @functools.cached_property
    def fingerprint(self) -> bytes:
        """What a path planned on these maps depends on: elevation, roughness, forbidden space.

        By content, so equal maps built apart (a host's robots of one model) share
        the planner's caches (:mod:`cams.planning.memo`).
        """
        t, digest = self.terrain, hashlib.blake2b(digest_size=16)
        digest.update(repr((t.shape, t.resolution, t.origin)).encode())
        for layer in (t.elevation, self.roughness, self.forbidden):
            digest.update(np.ascontiguousarray(layer).tobytes())
        return digest.digest()

    def at(self, layer: np.ndarray, x, y):
        """Value of one of these grids at world point(s) (nearest sample, clipped to the grid)."""
        return layer[self.terrain.world_to_cell(x, y, clip=True)]


def site_maps(
    mission: Mission, model: RobotModel, *, include_hidden: bool, terrain: Terrain | None = None
) -> SiteMaps:
    """The site maps of one robot model in a mission; pass ``terrain`` to reuse a grid."""
    f = mission.file
    return make_site_maps(
        terrain if terrain is not None else terrain_from_mission(mission),
        model,
        f.planner,
        f.prohibited,
        f.hidden_obstacles,
        include_hidden=include_hidden,
    )


def make_site_maps(
    terrain: Terrain,
    model: RobotModel,
    planner: PlannerSpec,
    prohibited: Sequence[Zone] = (),
    hidden: Sequence[Zone] = (),
    *,
    include_hidden: bool,
) -> SiteMaps:
    """Site maps from their parts; τ, ε, δ and the roughness method come from ``planner``."""
    res = terrain.resolution
    phi = roughness(terrain, model.geometry.footprint_radius, planner.roughness)
    k = slope(terrain)
    hard = within(challenging(phi, k, model), planner.tau, res)
    banned = zone_mask(terrain, prohibited, planner.epsilon)
    if terrain.nodata is not None:  # a DEM's unknown samples: prohibited, with the same margins
        banned |= within(terrain.nodata, planner.epsilon, res)
    unseen = zone_mask(terrain, hidden, planner.epsilon)
    forbidden = hard | banned | (unseen if include_hidden else False)
    slow = within(banned, planner.delta, res) & ~banned
    rough = phi > model.safety.rough_patch * model.limits.max_roughness
    return SiteMaps(
        terrain=terrain,
        roughness=phi,
        slope=k,
        challenging=hard,
        prohibited=banned,
        hidden=unseen,
        forbidden=forbidden,
        slow_zone=slow,
        rough_patch=rough,
        include_hidden=include_hidden,
    )


class Clearance:
    """Metres from a point to the forbidden space of a site (its samples' discs of radius res/2).

    Clearance is the distance to the nearest forbidden sample minus half a cell,
    floored at 0, or None when the site has no forbidden space.
    """

    def __init__(self, site: SiteMaps):
        blocked = np.argwhere(site.forbidden)
        self._half = 0.5 * site.terrain.resolution
        self._tree = (
            spatial.cKDTree(
                np.column_stack(site.terrain.cell_to_world(blocked[:, 0], blocked[:, 1]))
            )
            if len(blocked)
            else None
        )

    def at(self, x: float, y: float) -> float | None:
        """Clearance of the point (x, y)."""
        if self._tree is None:
            return None
        d, _ = self._tree.query((x, y))
        return max(0.0, float(d) - self._half)
