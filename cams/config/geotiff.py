"""GeoTIFF terrain (``[terrain] file = "site.tif"``): a surveyed DEM, read without trusting it.

The file is read with rasterio (``pip install 'cams[geo]'``), imported only when a
mission names a ``.tif``. Its header is checked first, against the budgets of
:mod:`cams.config.limits` as well as for what CAMS can use, before any elevation
is read:

- one band (``band``, 1 by default) of real numbers;
- a north-up grid (no rotation or shear) of square cells, whose size is the
  terrain's resolution;
- a projected coordinate reference system (CRS) in metres. A geographic CRS
  (degrees) or cells that are not square are refused with the command that
  fixes the file (``rio warp``, installed with rasterio), rather than
  resampled behind the user's back: the mission's coordinates, the zones
  drawn in GIS and the DEM then stay on one grid the user chose.

Sample (row 0, col 0) of the terrain is the centre of the DEM's lower-left
cell; rows grow north. Cells whose value is the band's no-data value (or
``[terrain] nodata``, or masked in the file, or NaN) are returned as a mask:
the terrain fills them and the planner forbids them with the margins of a
prohibited zone (:func:`cams.world.site.make_site_maps`).
"""

from __future__ import annotations

import functools
import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from cams.config import limits
from cams.config.terrain_file import TerrainFileError, check_file

SUFFIXES = (".tif", ".tiff")
INSTALL = "pip install 'cams[geo]'"
WARP = "rio warp"  # rasterio's command line: in every install that can read the file


def is_geotiff(name: str | Path) -> bool:
    """Whether a terrain file name is a GeoTIFF (by its suffix)."""
    return Path(name).suffix.lower() in SUFFIXES


@dataclass(frozen=True)
class DemHeader:
    """What a GeoTIFF's header says of its grid, checked; no elevation read yet."""

    rows: int
    cols: int
    resolution: float  # metres per cell, square
    corner: tuple[float, float]  # CRS x, y of sample (0, 0): the lower-left cell's centre
    flip_rows: bool  # the file's first row is the north one
    flip_cols: bool  # the file's first column is the east one
    crs: str  # "EPSG:32755", or the CRS's name
    crs_name: str  # "WGS 84 / UTM zone 55S"
    epsg: int | None
    wkt: str
    nodata: float | None  # the band's own no-data value

    @property
    def extent_crs(self) -> tuple[float, float, float, float]:
        """(xmin, ymin, xmax, ymax) of the samples, in the DEM's CRS."""
        x0, y0 = self.corner
        res = self.resolution
        return (x0, y0, x0 + (self.cols - 1) * res, y0 + (self.rows - 1) * res)

    def describe(self) -> str:
        """The CRS in one phrase, for ``cams validate``."""
        named = f" ({self.crs_name})" if self.crs_name and self.crs_name != self.crs else ""
        return f"{self.crs}{named}"


def _rasterio() -> Any:
    try:
        import rasterio
    except ImportError:
        raise TerrainFileError(
            f"reading a GeoTIFF needs rasterio, which is not installed: {INSTALL}"
        ) from None
    return rasterio


def read_header(path: Path, band: int = 1) -> DemHeader:
    """The checked header of ``band`` of a GeoTIFF; no elevation is read.

    Raises:
        TerrainFileError: rasterio is missing, the file is missing or unreadable,
            over the cell budget, of no real numbers, rotated, not of square
            cells, or not in a projected CRS in metres (each with how to fix it).
    """
    path = Path(path)
    check_file(path)
    stat = path.stat()
    return _header(str(path.resolve()), stat.st_mtime_ns, stat.st_size, band)


@functools.lru_cache(maxsize=16)
def _header(path: str, mtime: int, size: int, band: int) -> DemHeader:
    del mtime, size  # the cache's key only: a rewritten file is read again
    rasterio = _rasterio()
    try:
        with rasterio.open(path) as src:
            return _check(src, band, Path(path).name)
    except rasterio.errors.RasterioError as exc:
        raise TerrainFileError(f"not a readable GeoTIFF: {_first_line(exc)}") from None


def _first_line(exc: BaseException) -> str:
    return (str(exc).strip().splitlines() or [type(exc).__name__])[0][:300]


def _check(src: Any, band: int, name: str) -> DemHeader:
    """The header checks, in the order a user would fix them."""
    rows, cols = int(src.height), int(src.width)
    if not 1 <= band <= src.count:
        raise TerrainFileError(f"expected a band in 1..{src.count} (terrain.band), found {band}")
    cells = rows * cols
    if cells > limits.CELLS.value:
        raise TerrainFileError(f"{limits.CELLS.over(cells)}; {rows} x {cols} in the header")
    if min(rows, cols) < 2:
        raise TerrainFileError(f"expected a grid of at least 2 x 2, found {rows} x {cols}")
    dtype = str(src.dtypes[band - 1])
    try:
        real = np.dtype(dtype).kind in "iuf"
    except TypeError:
        real = False
    if not real:
        raise TerrainFileError(f"band {band}: expected real numbers, found {dtype}")
    crs = src.crs
    if crs is None or not crs.wkt:
        raise TerrainFileError(
            "expected a GeoTIFF with a coordinate reference system, found none "
            f"(give it one: rio edit-info --crs EPSG:CODE {name})"
        )
    t = src.transform
    a, b, c, d, e, f = (float(v) for v in (t.a, t.b, t.c, t.d, t.e, t.f))
    nodata = src.nodatavals[band - 1]
    # Reprojected corners hold no data: the warped file must say so where this one cannot.
    fill = "" if nodata is not None else " --src-nodata -9999 --dst-nodata -9999"
    if crs.is_geographic:
        lon, lat = c + a * cols / 2, f + e * rows / 2
        raise TerrainFileError(
            f"expected a projected CRS in metres, found geographic {_label(crs)} (degrees); "
            f"reproject it to a metric grid of square cells, e.g. {WARP} {name} "
            f"{Path(name).stem}-utm.tif --dst-crs {_utm(lon, lat)} --res METRES{fill}"
        )
    units, factor = crs.linear_units_factor
    if not math.isclose(float(factor), 1.0, rel_tol=1e-9):
        raise TerrainFileError(
            f"expected a CRS in metres, found {_label(crs)} in {units}; reproject it, e.g. "
            f"{WARP} {name} {Path(name).stem}-m.tif --dst-crs EPSG:CODE --res METRES{fill}"
        )
    if b != 0.0 or d != 0.0:
        raise TerrainFileError(
            f"expected a north-up grid, found a rotated or sheared one (transform "
            f"{', '.join(f'{v:.10g}' for v in (a, b, c, d, e, f))}); "
            f"resample it: {WARP} {name} {Path(name).stem}-north-up.tif --res {abs(a):g}{fill}"
        )
    if not (a and e and math.isclose(abs(a), abs(e), rel_tol=1e-9)):
        res = min(abs(a), abs(e)) or max(abs(a), abs(e))
        raise TerrainFileError(
            f"expected square cells, found {abs(a):g} x {abs(e):g} (x by y, CRS units); "
            f"resample it: {WARP} {name} {Path(name).stem}-square.tif --res {res:g}"
        )
    res = abs(a)
    if not 1e-6 <= res <= 1e6:
        raise TerrainFileError(f"expected cells of 1e-6 to 1e6 m, found {res:g} m")
    x0 = c + a * (cols - 0.5) if a < 0 else c + a * 0.5
    y0 = f + e * (rows - 0.5) if e < 0 else f + e * 0.5
    epsg = crs.to_epsg()
    return DemHeader(
        rows=rows,
        cols=cols,
        resolution=res,
        corner=(x0, y0),
        flip_rows=e < 0,
        flip_cols=a < 0,
        crs=f"EPSG:{epsg}" if epsg else _name(crs.wkt) or "a custom CRS",
        crs_name=_name(crs.wkt),
        epsg=int(epsg) if epsg else None,
        wkt=str(crs.wkt),
        nodata=None if nodata is None else float(nodata),
    )


def _name(wkt: str) -> str:
    found = re.match(r'\s*\w+\["([^"]*)"', wkt)
    return found[1] if found else ""


def _label(crs: Any) -> str:
    epsg = crs.to_epsg()
    return f"EPSG:{epsg}" if epsg else repr(_name(crs.wkt) or "a custom CRS")


def _utm(lon: float, lat: float) -> str:
    """The WGS 84 UTM zone's EPSG code at a longitude and latitude (for a hint)."""
    if not (math.isfinite(lon) and math.isfinite(lat) and -180 <= lon <= 180):
        return "EPSG:CODE"
    zone = min(int((lon + 180) // 6) + 1, 60)
    return f"EPSG:{(32600 if lat >= 0 else 32700) + zone}"


def read_dem(
    path: Path, band: int = 1, nodata: float | None = None
) -> tuple[np.ndarray, np.ndarray, DemHeader]:
    """Elevation (float64, row 0 south), no-data mask and header of a GeoTIFF band.

    No-data cells are those masked in the file (the band's no-data value or a
    mask band), equal to ``nodata`` when given, or not finite; their elevation
    is left NaN for the caller to fill.

    Raises:
        TerrainFileError: as :func:`read_header`, or the data cannot be read, or
            every cell is no-data.
    """
    header = read_header(path, band)  # the budgets hold before this reads a sample
    rasterio = _rasterio()
    try:
        with rasterio.open(path) as src:
            z = np.asarray(src.read(band), dtype=np.float64)
            masked = np.asarray(src.read_masks(band)) == 0
    except (rasterio.errors.RasterioError, MemoryError) as exc:
        raise TerrainFileError(f"band {band}: cannot read the data: {_first_line(exc)}") from None
    missing = masked | ~np.isfinite(z)
    if nodata is not None:
        missing |= z == nodata
    if header.flip_rows:
        z, missing = z[::-1], missing[::-1]
    if header.flip_cols:
        z, missing = z[:, ::-1], missing[:, ::-1]
    if missing.all():
        given = nodata if nodata is not None else header.nodata
        raise TerrainFileError(
            f"band {band}: expected some elevation, found every cell no-data "
            f"(no-data value {given if given is not None else 'none'})"
        )
    z = np.ascontiguousarray(z)
    z[missing] = np.nan
    return z, np.ascontiguousarray(missing), header
