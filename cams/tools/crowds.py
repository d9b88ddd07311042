"""Crowded traffic missions on flat ground, seeded: the traffic benchmark's and tests' sites.

Four kinds of crowd (:data:`KINDS`), each for any number of robots:

- ``dump``: every robot drops at a shared dump (its own point on the dump's edge) and leaves;
- ``pass``: two groups either side of a wall swap sides through one narrow gap;
- ``corridors``: one-robot-wide corridors, each with a passing bay, driven from both ends;
- ``crossing``: robots on a ring, each straight across to the far side.

Each robot's task starts half a metre ahead of it, so each takes its own.
"""

from __future__ import annotations

import math

KINDS = ("dump", "pass", "corridors", "crossing")

HEADER = """
[mission]
id = "{id}"
seed = {seed}
time_limit = {limit}
stranded_grace = {limit}
tick = 0.1

[terrain]
generator = "flat"
size = [{rows}, {cols}]
resolution = 0.5

[planner]
epsilon = 0.5
tau = 0.3
delta = 0.5

[alliance]
theta = 1.0
delta_fast = 5.0
delta_slow = 0.1
phi = {patience}
psi = {patience}
lambda = {patience}
"""


def header(mission_id: str, rows: int, cols: int, limit: float = 1500.0, seed: int = 1) -> str:
    """A flat site's mission header; ALLIANCE patient enough that nobody takes over a drive."""
    return HEADER.format(
        id=mission_id, seed=seed, limit=limit, rows=rows, cols=cols, patience=2 * limit
    )


def wall(zid: str, x0: float, y0: float, x1: float, y1: float) -> str:
    """A prohibited rectangle from (x0, y0) to (x1, y1), as mission TOML."""
    return (
        f'[[prohibited]]\nid = "{zid}"\nshape = "polygon"\n'
        f"points = [[{x0}, {y0}], [{x1}, {y0}], [{x1}, {y1}], [{x0}, {y1}]]\n"
    )


def _robot(rid: str, start: tuple[float, float, float]) -> str:
    x, y, th = start
    return (
        f'[[robots]]\nid = "{rid}"\nmodel = "atrv-mini"\nstart = [{x:.2f}, {y:.2f}, {th:.3f}]\n'
        'behaviors = ["survey"]\n'
    )


def _survey(tid: str, points: list[tuple[float, float]]) -> str:
    pts = ", ".join(f"[{x:.2f}, {y:.2f}]" for x, y in points)
    return f'[[tasks]]\nid = "{tid}"\nbehavior = "survey"\nparams = {{ points = [{pts}] }}\n'


def _binding(start: tuple[float, float, float]) -> tuple[float, float]:
    """A point just ahead of a robot's start: its own task begins there, so each takes its own."""
    x, y, th = start
    return x + 0.5 * math.cos(th), y + 0.5 * math.sin(th)


def crowd(kind: str, n: int, seed: int) -> str:
    """The mission text of one crowd: ``n`` robots, one survey task each."""
    starts: list[tuple[float, float, float]] = []
    ways: list[list[tuple[float, float]]] = []  # each robot's points after its binding one
    zones: list[str] = []
    if kind == "dump":
        spread = max(2.5, 1.8 * n / (2 * math.pi))  # drop points 1.8 m apart round the dump
        side = 2 * (spread + 4.0 + 1.6 * n / math.pi) + 8.0
        c = side / 2
        for i in range(n):
            a = 2 * math.pi * i / n
            r = side / 2 - 3.0
            starts.append((c + r * math.cos(a), c + r * math.sin(a), a + math.pi))
            drop = (c + spread * math.cos(a + 0.5), c + spread * math.sin(a + 0.5))
            ways.append([drop, (c + r * math.cos(a + 0.3), c + r * math.sin(a + 0.3))])
        rows = cols = int(side / 0.5)
    elif kind == "pass":
        height = 3.0 * ((n + 1) // 2) + 6.0
        mid = height / 2
        zones = [
            wall("south", 19.0, 0.0, 21.0, mid - 1.5),
            wall("north", 19.0, mid + 1.5, 21.0, height),
        ]
        for i in range(n):
            west = i % 2 == 0
            y = 3.0 + 3.0 * (i // 2)
            starts.append((4.0, y, 0.0) if west else (36.0, y, math.pi))
            ways.append([(34.0 if west else 6.0, height - y)])
        rows, cols = int(height / 0.5), 80
    elif kind == "corridors":
        lanes = max(1, n // 2)
        height = 8.0 * lanes  # corridors from x = 6 to 38, open ground at both ends
        for k in range(lanes):
            y = 8.0 * k + 4.0
            zones += [
                wall(f"s{k}", 6.0, y - 4.0, 38.0, y - 1.0),
                wall(f"nw{k}", 6.0, y + 1.0, 20.0, y + 4.0),
                wall(f"ne{k}", 24.0, y + 1.0, 38.0, y + 4.0),
                wall(f"bay{k}", 20.0, y + 3.5, 24.0, y + 4.0),
            ]
            starts += [(2.0, y, 0.0), (42.0, y, math.pi)]
            ways += [[(42.0, y)], [(2.0, y)]]
        rows, cols = int(height / 0.5), 88
    elif kind == "crossing":
        radius = max(8.0, 1.8 * n / math.pi)
        side = 2 * radius + 8.0
        c = side / 2
        for i in range(n):
            a = 2 * math.pi * i / n
            starts.append((c + radius * math.cos(a), c + radius * math.sin(a), a + math.pi))
            far = radius - 2.5  # short of the robot opposite's start
            ways.append([(c - far * math.cos(a), c - far * math.sin(a))])
        rows = cols = int(side / 0.5)
    else:
        raise ValueError(f"unknown crowd {kind!r}; known: {', '.join(KINDS)}")
    parts = [header(f"{kind}-{n}", rows, cols, seed=seed), *zones]
    for i, (start, way) in enumerate(zip(starts, ways, strict=True)):
        parts += [_robot(f"r{i}", start), _survey(f"t{i}", [_binding(start), *way])]
    return "\n".join(parts)
