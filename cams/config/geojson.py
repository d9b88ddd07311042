"""GeoJSON zones and points (drawn in QGIS and saved as GeoJSON), read without trusting them.

Parsed with the standard library's :mod:`json`: a FeatureCollection (or one
Feature) of Polygon, MultiPolygon and Point features. Each feature's id is its
``id_property`` property (``"id"`` by default, which also falls back to the
feature's own ``id`` member). Coordinates are in the DEM's CRS; a file's
``crs`` member, where it has one, must name the DEM's CRS. They are moved into
the mission's frame by :class:`Frame` (``[terrain] frame``). Every problem names
the file, the feature's index and its id, as
``FILE: key.path: zones.geojson features[3] (id 'pit'): expected ..., found ...``.
"""

from __future__ import annotations

import json
import re
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from cams.config import limits
from cams.config.geotiff import DemHeader
from cams.config.mission_checks import _polygon
from cams.config.schema import Problems, describe, spec

NAME = r"[A-Za-z0-9_-]+"
POLYGONS = ("Polygon", "MultiPolygon")


class GeoJSONError(ValueError):
    """A GeoJSON file that cannot be used at all; the message says why."""


@dataclass(frozen=True, kw_only=True)
class ZoneFile:
    """A ``[[prohibited]]`` or ``[[hidden_obstacles]]`` entry that reads its zones from a file."""

    file: str = spec(doc=".geojson with Polygon/MultiPolygon features, relative to the mission")
    id_property: str = spec("id", doc="the feature property that gives each zone its id")
    kind: str = spec("", doc="free text, for every zone of the file")


@dataclass(frozen=True, kw_only=True)
class PointRef:
    """A point taken from a Point feature: ``{ file = "points.geojson", feature = "dig-1" }``."""

    file: str = spec(doc=".geojson, relative to the mission file")
    feature: str = spec(doc="the id of a Point feature")
    id_property: str = spec("id", doc="the feature property that gives each point its id")
    theta: float | None = spec(None, doc="heading (rad), appended to make a pose [x, y, theta]")


@dataclass(frozen=True)
class Frame:
    """How GeoJSON coordinates become mission coordinates.

    ``header`` is the DEM's (None where the terrain has no CRS: a generator,
    ``.npy`` or ``.npz``, whose GeoJSON is written in mission coordinates);
    ``shift`` is subtracted from CRS coordinates (the DEM's lower-left sample in
    the ``local`` frame, nothing in ``crs``). ``usable`` is False when the
    terrain file itself is broken: coordinates are then taken as they are and
    no CRS is checked, since that problem is reported at ``terrain.file``.
    """

    header: DemHeader | None = None
    shift: tuple[float, float] = (0.0, 0.0)
    usable: bool = True

    def to_mission(self, x: float, y: float) -> list[float]:
        """Mission (x, y) of a point given in the file's coordinates."""
        return [x - self.shift[0], y - self.shift[1]]


@dataclass
class GeoFiles:
    """The GeoJSON files of one mission, each parsed once."""

    base: Path
    frame: Frame
    parsed: dict[str, tuple[list[Any], str | None] | GeoJSONError] = field(default_factory=dict)

    def features(self, name: str) -> list[Any]:
        """The features of file ``name``, its CRS checked against the DEM's."""
        if name not in self.parsed:
            try:
                self.parsed[name] = read_geojson(self.base / name)
            except GeoJSONError as exc:
                self.parsed[name] = exc
        found = self.parsed[name]
        if isinstance(found, GeoJSONError):
            raise found
        features, crs = found
        why = crs_mismatch(crs, self.frame)
        if why:
            raise GeoJSONError(f"{name}: {why}")
        return features


def read_geojson(path: Path) -> tuple[list[Any], str | None]:
    """The features of a GeoJSON file and the name in its ``crs`` member (None if none).

    Raises:
        GeoJSONError: the file is missing, too large, not UTF-8 JSON, or no
            FeatureCollection or Feature.
    """
    try:
        with open(path, "rb") as fh:
            raw = fh.read(int(limits.FILE_BYTES.value) + 1)
    except FileNotFoundError:
        raise GeoJSONError(f"file not found: {path}") from None
    except (OSError, ValueError) as exc:  # a directory, no permission, a NUL in the name
        raise GeoJSONError(f"cannot read {path}: {getattr(exc, 'strerror', None) or exc}") from None
    if len(raw) > limits.FILE_BYTES.value:
        raise GeoJSONError(f"{path.name}: {limits.FILE_BYTES.over(len(raw))}")

    def constant(name: str) -> float:
        raise ValueError(f"expected finite numbers, found {name}")

    try:
        doc = json.loads(raw.decode("utf-8"), parse_constant=constant)
    except UnicodeDecodeError as exc:
        raise GeoJSONError(f"{path.name}: expected UTF-8 text, found byte at {exc.start}") from None
    except (ValueError, RecursionError) as exc:
        raise GeoJSONError(f"{path.name}: not valid JSON: {str(exc)[:200]}") from None
    kind = doc.get("type") if isinstance(doc, dict) else None
    if kind == "Feature":
        features: Any = [doc]
    elif kind == "FeatureCollection":
        features = doc.get("features")
    else:
        found = f"type {kind!r}" if kind else describe(doc)
        raise GeoJSONError(f"{path.name}: expected a GeoJSON FeatureCollection, found {found}")
    if not isinstance(features, list):
        raise GeoJSONError(f"{path.name}: features: expected an array, found {describe(features)}")
    if len(features) > limits.LIST.value:
        raise GeoJSONError(f"{path.name}: features: {limits.LIST.over(len(features))}")
    return features, _crs_name(doc.get("crs"))


def _crs_name(member: Any) -> str | None:
    """The CRS named by an (old-style, as QGIS writes it) ``crs`` member."""
    if member is None:
        return None
    if isinstance(member, dict) and isinstance(member.get("properties"), dict):
        name = member["properties"].get("name")
        if isinstance(name, str):
            return name
    return repr(member)[:80]


def _epsg(name: str) -> int | None:
    """The EPSG code in a CRS name: ``EPSG:32755``, ``urn:ogc:def:crs:EPSG::32755``; CRS84."""
    if re.search(r"CRS84$", name):
        return 4326
    found = re.search(r"EPSG:(?:[0-9.]*:)?([0-9]+)$", name, re.IGNORECASE)
    return int(found[1]) if found else None


def crs_mismatch(name: str | None, frame: Frame) -> str:
    """Why a file whose ``crs`` member names ``name`` is not in the DEM's CRS ("" if it is)."""
    if name is None or not frame.usable:
        return ""  # no crs member: the DEM's CRS (or mission coordinates), as documented
    dem = frame.header
    if dem is None:
        return (
            f"expected no 'crs' member (the terrain has no CRS, so the file is read in "
            f"mission coordinates), found {name!r}; use a GeoTIFF terrain, or drop the member"
        )
    code = _epsg(name)
    if code is not None and dem.epsg is not None:
        same = code == dem.epsg
    else:
        same = _same_crs(name, dem.wkt)
    if same:
        return ""
    return (
        f"expected coordinates in the DEM's CRS {dem.crs}, found crs {name!r}; reproject the "
        f"layer to {dem.crs} (QGIS: Export > Save Features As; or ogr2ogr -t_srs {dem.crs})"
    )


def _same_crs(name: str, wkt: str) -> bool:
    try:
        import pyproj

        return bool(pyproj.CRS.from_user_input(name).equals(pyproj.CRS.from_wkt(wkt)))
    except Exception:  # noqa: BLE001 - pyproj missing or the name unknown: not the same
        return False


def feature_id(feature: Any, prop: str) -> str | None:
    """A feature's id: its ``prop`` property, or (for ``"id"``) its own ``id`` member."""
    if not isinstance(feature, dict):
        return None
    props = feature.get("properties")
    value = props.get(prop) if isinstance(props, dict) else None
    if value is None and prop == "id":
        value = feature.get("id")
    if isinstance(value, bool) or not isinstance(value, str | int):
        return None
    return str(value)


def _label(name: str, i: int, prop: str, ident: str | None) -> str:
    return f"{name} features[{i}]" + (f" ({prop} {ident!r})" if ident is not None else "")


def _position(value: Any) -> tuple[float, float] | None:
    if not isinstance(value, list) or len(value) < 2:
        return None
    x, y = value[0], value[1]
    if any(isinstance(v, bool) or not isinstance(v, int | float) for v in (x, y)):
        return None
    try:
        return float(x), float(y)
    except OverflowError:
        return None


def zones_of(
    entry: ZoneFile,
    where: str,
    files: GeoFiles,
    make: Callable[..., Any],
    problems: Problems,
) -> list[tuple[str, Any]]:
    """The zones of a zone file's Polygon/MultiPolygon features, each with its feature's label.

    ``make`` builds one zone (``Zone(id=..., shape="polygon", points=..., kind=...)``).
    Point features are skipped (they may be task points); other geometry, a
    missing or malformed id, a ring of fewer than 3 points and a
    self-intersecting ring are problems. Holes are ignored with a warning: the
    zone is its outer ring, which forbids more, never less.
    """
    try:
        features = files.features(entry.file)
    except GeoJSONError as exc:
        problems.add(where, str(exc))
        return []
    out: list[tuple[str, Any]] = []
    prop, before = entry.id_property, len(problems.lines)
    seen: dict[str, str] = {}
    for i, feature in enumerate(features):
        ident = feature_id(feature, prop)
        label = _label(entry.file, i, prop, ident)
        geometry = feature.get("geometry") if isinstance(feature, dict) else None
        kind = geometry.get("type") if isinstance(geometry, dict) else None
        if kind == "Point":
            continue
        if kind not in POLYGONS:
            problems.add(
                where, f"{label}: expected a Polygon or MultiPolygon (or a Point), found {kind!r}"
            )
            continue
        if ident is None or not re.fullmatch(NAME, ident):
            found = "none" if ident is None else repr(ident)
            problems.add(
                where,
                f"{label}: expected the zone's id in property {prop!r} (id_property), a name "
                f"matching {NAME}, found {found}",
            )
            continue
        assert isinstance(geometry, dict)
        coords = geometry.get("coordinates")
        parts = [coords] if kind == "Polygon" else coords
        if not isinstance(parts, list) or not parts:
            found = describe(coords)
            problems.add(where, f"{label}: coordinates: expected polygons, found {found}")
            continue
        for k, rings in enumerate(parts):
            zone_id = f"{ident}-{k + 1}" if len(parts) > 1 else ident
            part = f"{label} polygon {k}" if len(parts) > 1 else label
            points = _ring(rings, part, where, files.frame, problems)
            if points is None:
                continue
            if not _polygon(points, f"{where}: {part}", problems):
                continue
            if zone_id in seen:
                first = seen[zone_id]
                problems.add(where, f"{part}: duplicate zone id {zone_id!r} (first at {first})")
                continue
            seen[zone_id] = part
            out.append((part, make(id=zone_id, shape="polygon", points=points, kind=entry.kind)))
    if not out and len(problems.lines) == before:
        problems.add(where, f"{entry.file}: expected at least one Polygon or MultiPolygon feature")
    return out


def _ring(
    rings: Any, label: str, where: str, frame: Frame, problems: Problems
) -> list[tuple[float, ...]] | None:
    """The outer ring of one polygon in mission coordinates, the closing point dropped."""
    if not isinstance(rings, list) or not rings or not isinstance(rings[0], list):
        problems.add(where, f"{label}: expected an array of linear rings, found {describe(rings)}")
        return None
    if len(rings) > 1:
        problems.warn(where, f"{label}: {len(rings) - 1} hole(s) ignored: the zone is its outline")
    ring = rings[0]
    if len(ring) > limits.LIST.value:
        problems.add(where, f"{label}: {limits.LIST.over(len(ring))}")
        return None
    points: list[tuple[float, ...]] = []
    for j, value in enumerate(ring):
        p = _position(value)
        if p is None:
            problems.add(where, f"{label}: ring[{j}]: expected [x, y], found {describe(value)}")
            return None
        points.append(tuple(frame.to_mission(*p)))
    if len(points) > 1 and points[0] == points[-1]:
        points.pop()
    return points


def point_of(ref: PointRef, where: str, files: GeoFiles, problems: Problems) -> list[float] | None:
    """Mission [x, y] (or [x, y, theta] with ``theta``) of the Point feature a reference names."""
    try:
        features = files.features(ref.file)
    except GeoJSONError as exc:
        problems.add(where, str(exc))
        return None
    hits = [(i, f) for i, f in enumerate(features) if feature_id(f, ref.id_property) == ref.feature]
    if not hits:
        known = sorted(
            {
                ident
                for f in features
                if isinstance(f, dict)
                and isinstance(f.get("geometry"), dict)
                and f["geometry"].get("type") == "Point"
                and (ident := feature_id(f, ref.id_property)) is not None
            }
        )
        listing = ", ".join(known[:20]) + (", ..." if len(known) > 20 else "") or "none"
        problems.add(
            where,
            f"{ref.file}: expected a Point feature whose {ref.id_property!r} is "
            f"{ref.feature!r}, found none (points: {listing})",
        )
        return None
    i, feature = hits[0]
    label = _label(ref.file, i, ref.id_property, ref.feature)
    if len(hits) > 1:
        others = ", ".join(f"features[{j}]" for j, _ in hits[1:])
        problems.add(where, f"{label}: expected one feature with this id, found also {others}")
        return None
    geometry = feature.get("geometry")
    kind = geometry.get("type") if isinstance(geometry, dict) else None
    if kind != "Point":
        problems.add(where, f"{label}: expected a Point, found {kind!r}")
        return None
    assert isinstance(geometry, dict)
    p = _position(geometry.get("coordinates"))
    if p is None:
        found = describe(geometry.get("coordinates"))
        problems.add(where, f"{label}: coordinates: expected [x, y], found {found}")
        return None
    point = files.frame.to_mission(*p)
    return point + ([ref.theta] if ref.theta is not None else [])
