"""The map the page draws once: the terrain's hillshade, zones, chargers, task places, bodies.

Everything is in world metres; the page flips y. The hillshade is a PNG (a data
URL), one pixel per elevation sample, lit from the north-west as maps are.
"""

from __future__ import annotations

import base64
import io
import math
from typing import Any

import numpy as np

from cams.config.mission import Mission, Zone
from cams.config.params import task_points
from cams.world.terrain import Terrain, terrain_from_mission

AZIMUTH, ALTITUDE = math.radians(315.0), math.radians(45.0)  # the light: from the north-west
GROUND = np.array([0.80, 0.72, 0.58])  # the colour of lit, level ground
LOW, HIGH = 0.35, 1.0  # brightness of a slope facing away from the light, and towards it


def site(mission: Mission) -> dict[str, Any]:
    """The static part of the page, as JSON: extent, hillshade, zones, chargers, tasks, robots."""
    terrain = terrain_from_mission(mission)
    x0, y0 = terrain.origin
    rows, cols = terrain.shape
    res = terrain.resolution
    half = res / 2
    models = {r.id: mission.model_of(r.id) for r in mission.robots}
    return {
        "mission": mission.id,
        "extent": [x0 - half, y0 - half, x0 + cols * res - half, y0 + rows * res - half],
        "cell": terrain.resolution,
        "tick": mission.file.mission.tick,
        "hillshade": "data:image/png;base64," + base64.b64encode(hillshade_png(terrain)).decode(),
        "zones": [zone(z) for z in mission.file.prohibited],
        "chargers": [
            {"id": c.id, "at": list(c.at), "slots": c.slots} for c in mission.file.chargers
        ],
        "tasks": [
            {
                "id": t.id,
                "behavior": t.behavior,
                "points": [list(xy[:2]) for _, xy in task_points(t)],
            }
            for t in mission.tasks
        ],
        "robots": [
            {"id": rid, "radius": m.geometry.footprint_radius, "battery": m.battery is not None}
            for rid, m in models.items()
        ],
    }


def zone(z: Zone) -> dict[str, Any]:
    """A prohibited zone: a circle ``[x, y, r]`` or a polygon's points."""
    out: dict[str, Any] = {"id": z.id, "kind": z.kind}
    if z.shape == "circle":
        assert z.center is not None and z.radius is not None
        out["circle"] = [z.center[0], z.center[1], z.radius]
    else:
        out["polygon"] = [list(p) for p in z.points or []]
    return out


def hillshade(terrain: Terrain) -> np.ndarray:
    """RGB in [0, 1], row 0 the northmost (an image's top): ground lit from the north-west."""
    z = np.nan_to_num(np.asarray(terrain.elevation, dtype=float), nan=0.0)
    if min(z.shape) < 2:
        shade = np.ones_like(z)
    else:
        dzdy, dzdx = np.gradient(z, terrain.resolution)  # rows grow north, columns east
        light = (np.cos(ALTITUDE) * np.sin(AZIMUTH), np.cos(ALTITUDE) * np.cos(AZIMUTH))
        lit = (np.sin(ALTITUDE) - dzdx * light[0] - dzdy * light[1]) / np.sqrt(
            1.0 + dzdx**2 + dzdy**2
        )  # the unit normal (-dz/dx, -dz/dy, 1) against the light's direction
        shade = np.clip(lit / np.sin(ALTITUDE), 0.0, 1.0)  # level ground: 1
    bright = LOW + (HIGH - LOW) * shade
    rgb = bright[..., None] * GROUND
    nodata = np.isnan(np.asarray(terrain.elevation, dtype=float))
    rgb[nodata] = 0.0  # no data: black, as the report draws it
    return np.flipud(rgb)


def hillshade_png(terrain: Terrain) -> bytes:
    """The hillshade as PNG bytes."""
    from matplotlib.image import imsave  # only the console's start pays for it

    buf = io.BytesIO()
    imsave(buf, hillshade(terrain), format="png")
    return buf.getvalue()
