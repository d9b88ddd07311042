"""Checks of a mission that span fields: budgets, ordered ranges, zone geometry, haul sources.

Each field on its own is checked by the schema (:mod:`cams.config.schema`); what
only makes sense together is checked here, and the work a mission asks for is
checked against :mod:`cams.config.limits` before anything is built.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from typing import Any

from cams.config import limits
from cams.config.schema import Problems

# The mission's dataclasses are typed ``Any`` here: cams.config.mission imports this
# module, so importing them back would be a circle.
Extent = tuple[float, float, float, float]
MAX_POLYGON = 1000  # points of one polygon (its self-intersection check is quadratic)
#: A zenoh endpoint: ``proto/address``; the IP protocols need ``host:port``.
ENDPOINT = re.compile(r"[a-z][a-z0-9-]*/\S+")
IP_PROTOCOLS = ("tcp", "udp", "tls", "quic", "ws")
PORTED = re.compile(rf"({'|'.join(IP_PROTOCOLS)})/(?P<host>.+):(?P<port>[0-9]{{1,5}})")


def check_budgets(
    info: Any | None,
    terrain: Any | None,
    shape: tuple[int, int] | None,
    robots: Sequence[Any],
    models: dict[str, Any],
    problems: Problems,
) -> bool:
    """Tick, sub-steps, generator counts, grid cells and cost memory; False if over budget.

    ``shape`` is the grid's (rows, cols): the generator's size or the file's header.
    """
    ok = tick_ok = True
    if info is not None:
        low, high = limits.TICK_MIN.value, limits.TICK_MAX.value
        if not low <= info.tick <= high:
            problems.add(
                "mission.tick",
                f"expected a tick in [{low:g}, {high:g}] s, found {info.tick:g} (change the "
                f"range with {limits.TICK_MIN.env} and {limits.TICK_MAX.env})",
            )
            ok = tick_ok = False
    if terrain is not None and terrain.generator == "mars":
        for key, limit in (("craters", limits.CRATERS), ("boulders", limits.BOULDERS)):
            count = getattr(terrain.mars, key)
            if count > limit.value:
                problems.add(f"terrain.mars.{key}", limit.over(count))
                ok = False
    if shape is not None:
        where = "terrain.size" if terrain is None or terrain.file is None else "terrain.file"
        cells = shape[0] * shape[1]
        if cells > limits.CELLS.value:
            problems.add(where, f"{limits.CELLS.over(cells)}; {shape[0]} x {shape[1]}")
            return False
        need = cells * limits.COST_BYTES_PER_CELL  # the same for every model on one grid
        if models and need > limits.COST_BYTES.value:
            problems.add(where, f"cost arrays of each robot model: {limits.COST_BYTES.over(need)}")
            ok = False
    for i, robot in enumerate(robots):
        model = models.get(robot.model)
        if info is None or model is None or not tick_ok:  # a bad tick is one problem
            continue
        steps = info.tick * model.tracking.control_rate
        if steps > limits.SUBSTEPS.value:
            problems.add(f"robots[{i}].model", limits.SUBSTEPS.over(steps))
            ok = False
    return ok


def check_terrain_ranges(terrain: Any, problems: Problems) -> bool:
    """The generator's min-max pairs are in order; False if the origin is no sane coordinate."""
    for key in ("crater_radius", "boulder_radius"):
        low, high = getattr(terrain.mars, key)
        if low > high:
            problems.add(
                f"terrain.mars.{key}", f"expected [min, max] with min <= max, found [{low}, {high}]"
            )
    return _coordinates(terrain.origin, "terrain.origin", problems)


def check_extent(extent: Extent, problems: Problems) -> bool:
    """The terrain spans a sane range of coordinates (a resolution of 1e308 does not)."""
    far = max(abs(v) for v in extent)
    if far > limits.COORDINATE.value:
        problems.add("terrain.resolution", limits.COORDINATE.over(far, " m"))
        return False
    return True


def check_zone(zone: Any, where: str, extent: Extent | None, problems: Problems) -> None:
    """A circle or a simple polygon, of sane coordinates; a warning when off the terrain."""
    if zone.shape == "circle":
        if zone.points is not None:
            problems.add(f"{where}.points", "a circle takes 'center' and 'radius', not points")
        if zone.center is None or zone.radius is None:
            problems.add(where, "a circle needs 'center' and 'radius'")
            return
        if not _coordinates(zone.center, f"{where}.center", problems):
            return
        if zone.radius > limits.COORDINATE.value:
            problems.add(f"{where}.radius", limits.COORDINATE.over(zone.radius, " m"))
            return
        cx, cy = zone.center
        lo = (cx - zone.radius, cy - zone.radius)
        hi = (cx + zone.radius, cy + zone.radius)
    else:
        if zone.center is not None or zone.radius is not None:
            problems.add(where, "a polygon takes 'points', not center/radius")
        points = zone.points or []
        if not _polygon(points, f"{where}.points", problems):
            return
        lo = (min(p[0] for p in points), min(p[1] for p in points))
        hi = (max(p[0] for p in points), max(p[1] for p in points))
    if extent is not None and (
        hi[0] < extent[0] or lo[0] > extent[2] or hi[1] < extent[1] or lo[1] > extent[3]
    ):
        problems.warn(where, f"zone {zone.id!r} lies wholly off the terrain; it has no effect")


def _coordinates(point: Sequence[float], where: str, problems: Problems) -> bool:
    far = max((abs(v) for v in point), default=0.0)
    if far > limits.COORDINATE.value:
        problems.add(where, limits.COORDINATE.over(far, " m"))
        return False
    return True


def _polygon(points: Sequence[Any], where: str, problems: Problems) -> bool:
    """At least 3 distinct points, sane coordinates, no two edges crossing."""
    if len(points) > MAX_POLYGON:
        problems.add(where, f"expected at most {MAX_POLYGON} points, found {len(points)}")
        return False
    if not all(_coordinates(p, f"{where}[{i}]", problems) for i, p in enumerate(points)):
        return False
    distinct = {tuple(p) for p in points}
    if len(distinct) < 3:
        problems.add(where, f"a polygon needs at least 3 distinct points, found {len(distinct)}")
        return False
    n = len(points)
    for i in range(n):
        a, b = points[i], points[(i + 1) % n]
        for j in range(i + 2, n):
            if i == 0 and j == n - 1:
                continue  # the closing edge shares a vertex with the first
            c, d = points[j], points[(j + 1) % n]
            if _cross(a, b, c, d):
                problems.add(where, f"expected a simple polygon, found edges {i} and {j} crossing")
                return False
    return True


def _cross(a: Any, b: Any, c: Any, d: Any) -> bool:
    """Whether segments ab and cd intersect (touching counts)."""

    def orient(p: Any, q: Any, r: Any) -> float:
        return float((q[0] - p[0]) * (r[1] - p[1]) - (q[1] - p[1]) * (r[0] - p[0]))

    def on(p: Any, q: Any, r: Any) -> bool:
        inside = min(p[0], q[0]) <= r[0] <= max(p[0], q[0])
        return bool(inside and min(p[1], q[1]) <= r[1] <= max(p[1], q[1]))

    d1, d2, d3, d4 = orient(c, d, a), orient(c, d, b), orient(a, b, c), orient(a, b, d)
    if ((d1 > 0) != (d2 > 0)) and ((d3 > 0) != (d4 > 0)) and 0 not in (d1, d2, d3, d4):
        return True
    return (
        (d1 == 0 and on(c, d, a))
        or (d2 == 0 and on(c, d, b))
        or (d3 == 0 and on(a, b, c))
        or (d4 == 0 and on(a, b, d))
    )


def check_routers(bus: Any, problems: Problems) -> None:
    """``[bus] routers``: distinct endpoints, and no role they cannot play with routers apart.

    Mission control joins separate routers as a client, so it listens nowhere
    (``control`` would be ignored); the access-control list of ``security`` is
    enforced by control as the router, which separate routers do not carry.
    """
    seen: set[str] = set()
    for i, ep in enumerate(bus.routers):
        where = f"bus.routers[{i}]"
        ported = PORTED.fullmatch(ep)
        if not ENDPOINT.fullmatch(ep) or (ep.split("/")[0] in IP_PROTOCOLS and not ported):
            problems.add(where, f"expected an endpoint proto/host:port, found {ep!r}")
        elif ported and not 0 < int(ported["port"]) < 65536:
            problems.add(where, f"expected a port in 1..65535, found {ported['port']} in {ep!r}")
        elif ep in seen:
            problems.add(where, f"expected each router once, found {ep!r} again")
        seen.add(ep)
    if bus.routers and bus.control:
        problems.add(
            "bus.control",
            "expected no control endpoint with bus.routers (control joins the routers as a "
            f"client and listens nowhere), found {bus.control!r}",
        )
    if bus.routers and bus.security:
        problems.add(
            "bus.security",
            "expected no security with bus.routers: the access-control list is enforced by "
            "mission control as the router, and separate routers do not carry it yet",
        )
