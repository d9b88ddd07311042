"""A mission's geodata: a GeoTIFF terrain's frame, and zones and points from GeoJSON files.

:func:`resolve` runs on the mission's raw table before it is typed. It reads the
GeoTIFF's header (if the terrain is one) to learn the frame, then

- replaces every point reference ``{ file = "points.geojson", feature = "dig-1" }``
  (with ``theta = ...`` for a pose) in ``[[robots]]``, ``[[tasks]]`` (their
  ``params`` included) and ``[[chargers]]`` by the point's mission coordinates,
  so the usual checks see an ordinary ``[x, y]``;
- loads ``[[prohibited]]`` and ``[[hidden_obstacles]]`` itself where an entry
  names a ``file``, so each zone of the file and each zone written in TOML is
  reported at its own place.

:func:`check_dem_terrain` is the ``[terrain]`` check of a GeoTIFF: its header
against the budgets, its keys against the file, and the extent in the frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from cams.config import limits
from cams.config.geojson import Frame, GeoFiles, PointRef, ZoneFile, point_of, zones_of
from cams.config.geotiff import is_geotiff, read_dem, read_header
from cams.config.schema import Problems, describe, load
from cams.config.terrain_file import TerrainFileError

Extent = tuple[float, float, float, float]
ZONE_GROUPS = ("prohibited", "hidden_obstacles")
POINT_SECTIONS = ("robots", "tasks", "chargers")
POSES = ("start", "goal")  # keys that take [x, y, theta]


def frame_of(terrain: Any, base: Path) -> Frame:
    """The frame GeoJSON coordinates are read in, from the raw ``[terrain]`` table."""
    if not isinstance(terrain, dict):
        return Frame(usable=False)
    file, band = terrain.get("file"), terrain.get("band", 1)
    if not isinstance(file, str) or not is_geotiff(file):
        return Frame(usable=isinstance(terrain.get("generator"), str) or isinstance(file, str))
    try:
        header = read_header(base / file, band if type(band) is int else 1)
    except TerrainFileError:
        return Frame(usable=False)  # said at terrain.file
    local = terrain.get("frame", "local") != "crs"
    return Frame(header=header, shift=header.corner if local else (0.0, 0.0))


@dataclass
class GeoData:
    """Zone groups loaded from their raw entries, and where each zone was written."""

    files: GeoFiles
    loaded: dict[str, list[Any]] = field(default_factory=dict)
    #: Per group, each zone's key path and, for a file's zone, its feature's label.
    places: dict[str, list[tuple[str, str | None]]] = field(default_factory=dict)

    def placed(
        self, group: str, zones: list[Any], extent: Extent | None, problems: Problems
    ) -> list[tuple[str, Any]]:
        """Each zone of ``group`` with its place; a file's zone wholly off the terrain is refused.

        Zones written in the mission are placed ``group[i]``; a zone wholly off the
        terrain is only a warning there, but from a file it says the file is in
        another CRS or frame.
        """
        if group not in self.places:
            return [(f"{group}[{i}]", z) for i, z in enumerate(zones)]
        out = []
        for (where, label), zone in zip(self.places[group], zones, strict=True):
            if label is None:
                out.append((where, zone))
                continue
            if extent is not None and _off(zone.points, extent):
                xs, ys = [p[0] for p in zone.points], [p[1] for p in zone.points]
                problems.add(
                    where,
                    f"{label}: expected a zone on the terrain x [{_n(extent[0])}, "
                    f"{_n(extent[2])}], y [{_n(extent[1])}, {_n(extent[3])}], found x "
                    f"[{_n(min(xs))}, {_n(max(xs))}], y [{_n(min(ys))}, {_n(max(ys))}] (is the "
                    "file in another CRS, or the terrain's frame not the one meant?)",
                )
                continue
            out.append((f"{where}: {label}", zone))
        return out


def _n(value: float) -> str:
    return f"{value:.10g}"  # CRS coordinates (northings of 5e6 m) to the millimetre


def _off(points: list[tuple[float, ...]], extent: Extent) -> bool:
    xs, ys = [p[0] for p in points], [p[1] for p in points]
    return max(xs) < extent[0] or min(xs) > extent[2] or max(ys) < extent[1] or min(ys) > extent[3]


def resolve(
    table: dict[str, Any], path: Path, zone_cls: type, problems: Problems
) -> tuple[dict[str, Any], GeoData]:
    """The raw table with point references resolved and file zone groups taken out.

    ``zone_cls`` is the mission's ``Zone``. Groups that name a file are in the
    returned :class:`GeoData` (``loaded``, typed zones), not in the table.
    """
    frame = frame_of(table.get("terrain"), path.parent)
    geo = GeoData(GeoFiles(path.parent, frame))
    out = dict(table)
    for group in ZONE_GROUPS:
        entries = table.get(group)
        if not isinstance(entries, list) or not any(
            isinstance(e, dict) and "file" in e for e in entries
        ):
            continue  # the schema loads it as usual
        del out[group]
        if len(entries) > limits.LIST.value:
            problems.add(group, limits.LIST.over(len(entries)))
            entries = []
        zones: list[Any] = []
        places: list[tuple[str, str | None]] = []
        for i, entry in enumerate(entries):
            where = f"{group}[{i}]"
            if isinstance(entry, dict) and "file" in entry:
                spec = load(ZoneFile, entry, where, problems)
                if spec is not None:
                    made = zones_of(spec, f"{where}.file", geo.files, zone_cls, problems)
                    zones += [z for _, z in made]
                    places += [(f"{where}.file", label) for label, _ in made]
                continue
            zone = load(zone_cls, entry, where, problems)
            if zone is not None:
                zones.append(zone)
                places.append((where, None))
        geo.loaded[group], geo.places[group] = zones, places
    for section in POINT_SECTIONS:
        if section in out:
            out[section] = _points(out[section], section, "", geo.files, problems)
    return out, geo


def _points(value: Any, where: str, key: str, files: GeoFiles, problems: Problems) -> Any:
    """``value`` with every point reference in it replaced by its coordinates."""
    if isinstance(value, list):
        return [_points(v, f"{where}[{i}]", key, files, problems) for i, v in enumerate(value)]
    if not isinstance(value, dict):
        return value
    if "file" in value and "feature" in value:
        ref = load(PointRef, value, where, problems)
        point = point_of(ref, where, files, problems) if ref is not None else None
        if point is not None:
            return point
        # Already said: a stand-in of the right length, so the schema says nothing more.
        theta = ref.theta if ref is not None and ref.theta is not None else 0.0
        pose = key in POSES or "theta" in value
        return _stand_in(files.frame) + ([theta] if pose else [])
    return {k: _points(v, f"{where}.{k}", str(k), files, problems) for k, v in value.items()}


def _stand_in(frame: Frame) -> list[float]:
    """A point on the terrain of the frame, where one is known."""
    if frame.header is None:
        return [0.0, 0.0]
    x0, y0, x1, y1 = frame.header.extent_crs
    return frame.to_mission((x0 + x1) / 2, (y0 + y1) / 2)


def check_dem_terrain(
    t: Any, base: Path, problems: Problems
) -> tuple[tuple[int, int] | None, Extent | None]:
    """A GeoTIFF ``[terrain]``: (rows, cols) and extent in the mission's frame, or Nones.

    The header is checked against the budgets before any sample is read; then
    the band is read once, so a file whose data cannot be read, or is all
    no-data, is a problem here rather than a failure when the mission starts.
    """
    file = base / t.file
    try:
        header = read_header(file, t.band)
    except TerrainFileError as exc:
        problems.add("terrain.file", str(exc))
        return None, None
    rows, cols, res = header.rows, header.cols, header.resolution
    if t.resolution is not None and not math.isclose(t.resolution, res):
        problems.add("terrain.resolution", f"the GeoTIFF says {res:g} m; drop one")
    if tuple(t.origin) != (0.0, 0.0):
        problems.add(
            "terrain.origin",
            "expected no origin with a GeoTIFF (frame = 'local' puts its lower-left sample at "
            "[0, 0], frame = 'crs' at its CRS coordinates), found "
            f"[{t.origin[0]:g}, {t.origin[1]:g}]",
        )
    try:
        read_dem(file, t.band, t.nodata)
    except TerrainFileError as exc:
        problems.add("terrain.file", str(exc))
        return None, None
    x0, y0 = header.corner if t.frame == "crs" else (0.0, 0.0)
    return (rows, cols), (x0, y0, x0 + (cols - 1) * res, y0 + (rows - 1) * res)


def check_plain_terrain(t: Any, problems: Problems) -> None:
    """The GeoTIFF-only keys, refused on a generator, ``.npy`` or ``.npz`` terrain."""
    source = f"{t.file!r}" if t.file else f"generator {t.generator!r}"
    if t.band != 1:
        problems.add("terrain.band", f"expected a band only with a GeoTIFF, found {source}")
    if t.frame != "local":
        problems.add(
            "terrain.frame",
            f"expected frame = 'crs' only with a GeoTIFF (it has a CRS), found {source}",
        )
    if t.nodata is not None:
        problems.add("terrain.nodata", f"expected nodata only with a GeoTIFF, found {source}")


def frame_line(t: Any, base: Path) -> str | None:
    """``cams validate``'s line on a GeoTIFF's frame and CRS (None for other terrain)."""
    if t.file is None or not is_geotiff(t.file):
        return None
    try:
        header = read_header(base / t.file, t.band)
    except TerrainFileError as exc:
        return f"unreadable: {describe(str(exc))}"
    x0, y0 = header.corner
    where = (
        f"local: metres from the DEM's lower-left sample ({x0:.3f}, {y0:.3f} in the CRS)"
        if t.frame == "local"
        else "crs: mission coordinates are the DEM's CRS coordinates"
    )
    return f"{where}; CRS {header.describe()}, {header.resolution:g} m cells, band {t.band}"
