"""The site in Foxglove's schemas: terrain elevation as a ``Grid``, zones and task places.

The outlines of prohibited zones and their margins are the contours of the same
grown masks the planner uses (:func:`cams.world.site.zone_mask`), so what the
3-D view draws is what the robots avoid, for circles and polygons alike.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence

import contourpy
import numpy as np
from foxglove.messages import (
    Color,
    CubePrimitive,
    CylinderPrimitive,
    Grid,
    LinePrimitive,
    LinePrimitiveLineType,
    PackedElementField,
    PackedElementFieldNumericType,
    Point3,
    Pose,
    Quaternion,
    SceneEntity,
    SceneUpdate,
    TextPrimitive,
    Timestamp,
    Vector2,
    Vector3,
)

from cams.config.mission import Mission
from cams.config.params import task_points
from cams.world.site import zone_mask
from cams.world.terrain import Terrain

WORLD = "world"  # the frame every site entity and every robot transform hangs from
LIFT = 0.05  # m drawn above the ground, so lines are not hidden in it

RED = Color(r=0.9, g=0.1, b=0.1, a=0.9)
ORANGE = Color(r=1.0, g=0.6, b=0.0, a=0.9)
PURPLE = Color(r=0.6, g=0.2, b=0.8, a=0.9)
BLUE = Color(r=0.1, g=0.4, b=0.9, a=0.8)
BROWN = Color(r=0.55, g=0.35, b=0.15, a=0.8)
WHITE = Color(r=1.0, g=1.0, b=1.0, a=1.0)


def stamp(t: float) -> Timestamp:
    """Simulated seconds as a Foxglove timestamp."""
    ns = nanoseconds(t)
    return Timestamp(sec=ns // 1_000_000_000, nsec=ns % 1_000_000_000)


def nanoseconds(t: float) -> int:
    """Simulated seconds as integer nanoseconds (MCAP log time); negative times clip to 0."""
    return max(0, round(t * 1e9))


def yaw(theta: float) -> Quaternion:
    """The rotation by ``theta`` about z."""
    return Quaternion(x=0.0, y=0.0, z=math.sin(theta / 2), w=math.cos(theta / 2))


def ground(terrain: Terrain, x: float, y: float) -> float:
    """Elevation at the sample nearest (x, y), clipped onto the grid."""
    r, c = terrain.world_to_cell(x, y, clip=True)
    return float(terrain.elevation[int(r), int(c)])


def terrain_grid(terrain: Terrain, t: float = 0.0) -> Grid:
    """The elevation grid, cell (row, col) centred on the sample it holds."""
    res = terrain.resolution
    x0, y0 = terrain.origin
    rows, cols = terrain.shape
    data = np.ascontiguousarray(terrain.elevation, dtype="<f4")
    return Grid(
        timestamp=stamp(t),
        frame_id=WORLD,
        pose=Pose(position=Vector3(x=x0 - res / 2, y=y0 - res / 2, z=0.0), orientation=yaw(0.0)),
        column_count=cols,
        cell_size=Vector2(x=res, y=res),
        row_stride=4 * cols,
        cell_stride=4,
        fields=[
            PackedElementField(
                name="elevation", offset=0, type=PackedElementFieldNumericType.Float32
            )
        ],
        data=data.tobytes(),
    )


def outlines(terrain: Terrain, mask: np.ndarray) -> list[np.ndarray]:
    """The boundary loops of a cell mask, as (N, 2) world x, y arrays."""
    if not mask.any():
        return []
    xs = terrain.origin[0] + terrain.resolution * np.arange(terrain.shape[1])
    ys = terrain.origin[1] + terrain.resolution * np.arange(terrain.shape[0])
    gen = contourpy.contour_generator(xs, ys, mask.astype(float))
    return [np.asarray(line) for line in gen.lines(0.5) if len(line) > 1]


def line_strip(terrain: Terrain, xy: np.ndarray, color: Color, thickness: float) -> LinePrimitive:
    """A line strip over the ground through the (N, 2) points."""
    xy = np.asarray(xy, dtype=float).reshape(-1, 2)
    rows, cols = terrain.world_to_cell(xy[:, 0], xy[:, 1], clip=True)
    zs = terrain.elevation[rows.astype(int), cols.astype(int)] + LIFT
    points = [Point3(x=float(x), y=float(y), z=float(z)) for (x, y), z in zip(xy, zs, strict=True)]
    return LinePrimitive(
        type=LinePrimitiveLineType.LineStrip,
        pose=Pose(position=Vector3(x=0.0, y=0.0, z=0.0), orientation=yaw(0.0)),
        thickness=thickness,
        scale_invariant=True,
        points=points,
        color=color,
    )


def _marker(terrain: Terrain, xy: Sequence[float], color: Color, size: float) -> CylinderPrimitive:
    """A short upright cylinder standing on the ground at ``xy``."""
    x, y = float(xy[0]), float(xy[1])
    return CylinderPrimitive(
        pose=Pose(
            position=Vector3(x=x, y=y, z=ground(terrain, x, y) + size / 2), orientation=yaw(0.0)
        ),
        size=Vector3(x=size, y=size, z=size),
        bottom_scale=1.0,
        top_scale=1.0,
        color=color,
    )


def _label(terrain: Terrain, xy: Sequence[float], text: str) -> TextPrimitive:
    x, y = float(xy[0]), float(xy[1])
    return TextPrimitive(
        pose=Pose(position=Vector3(x=x, y=y, z=ground(terrain, x, y) + 1.0), orientation=yaw(0.0)),
        billboard=True,
        font_size=14.0,
        scale_invariant=True,
        color=WHITE,
        text=text,
    )


def site_update(
    mission: Mission, terrain: Terrain, found: Iterable[tuple[int, int]], t: float = 0.0
) -> SceneUpdate:
    """Zones with their ε margin and δ slow zone, task sites, dump points, found obstacle cells."""
    p = mission.file.planner
    zones = mission.file.prohibited
    entities = []
    if zones:
        rings = [
            (0.0, RED, 3.0),  # the zone itself
            (p.epsilon, RED, 1.5),  # the ε margin: prohibited to the planner
            (p.epsilon + p.delta, ORANGE, 1.0),  # the δ slow zone around it
        ]
        lines = [
            line_strip(terrain, loop, color, width)
            for grow, color, width in rings
            for loop in outlines(terrain, zone_mask(terrain, zones, grow))
        ]
        entities.append(world_entity(stamp(t), "prohibited", lines=lines))
    cylinders, texts = [], []
    for task in mission.tasks:
        where = [xy for _, xy in task_points(task)]  # site, goal, then the params' points
        for key, xy in task_points(task):
            site = key in ("site", "goal")
            cylinders.append(_marker(terrain, xy, BROWN if site else BLUE, 0.6 if site else 0.3))
        if where:  # the task's name at its first place
            texts.append(_label(terrain, where[0], task.id))
        for key, xy in task_points(task):
            if key.startswith("params.") and "[" not in key:  # a single named point, e.g. dump
                texts.append(_label(terrain, xy, f"{task.id} {key.removeprefix('params.')}"))
    entities.append(world_entity(stamp(t), "tasks", cylinders=cylinders, texts=texts))
    res = terrain.resolution
    cubes = []
    for row, col in sorted(set(found)):
        x, y = terrain.cell_to_world(row, col)
        z = float(terrain.elevation[row, col])
        cubes.append(
            CubePrimitive(
                pose=Pose(position=Vector3(x=float(x), y=float(y), z=z + 0.25), orientation=yaw(0)),
                size=Vector3(x=res, y=res, z=0.5),
                color=PURPLE,
            )
        )
    entities.append(world_entity(stamp(t), "hidden_found", cubes=cubes))
    return SceneUpdate(entities=entities)


def world_entity(ts: Timestamp, ident: str, **primitives: list) -> SceneEntity:
    """A scene entity ``ident`` in the world frame, made of ``primitives`` (lines=[...], ...)."""
    return SceneEntity(timestamp=ts, frame_id=WORLD, id=ident, **primitives)
