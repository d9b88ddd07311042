"""Mission files (``missions/*.toml``): the typed model and its validation.

A mission says who does what where: the terrain, prohibited zones and hidden
obstacles, planner weights and margins, ALLIANCE defaults, the robots and the
tasks. :func:`load_mission` reports every problem at once, each as
``FILE: key.path: what was expected, what was found``.

World frame: x east, y north, metres. Elevation sample (row, col) lies at
``(origin_x + col * resolution, origin_y + row * resolution)``, so the terrain
covers ``[origin_x, origin_x + (cols - 1) * resolution]`` in x and likewise in y.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from cams.config.registry import installed_behaviors, load_behavior
from cams.config.robot_model import RobotModel, available_models, load_robot_model
from cams.config.schema import Problems, ValidationError, load, load_field, read_toml, spec

NAME = r"[A-Za-z0-9_-]+"  # ids become zenoh key-expression chunks
POSITIVE = {"min": 0.0, "min_exclusive": True}
NON_NEGATIVE = {"min": 0.0}


@dataclass(frozen=True, kw_only=True)
class MissionInfo:
    """The ``[mission]`` table."""

    id: str = spec(pattern=NAME)
    seed: int = spec(0, min=0)
    time_limit: float = spec(600.0, **POSITIVE, doc="simulated seconds")
    speed: float = spec(50.0, **POSITIVE, doc="simulated seconds per wall second")
    tick: float = spec(0.1, **POSITIVE, doc="simulated seconds per clock tick")
    stranded_grace: float = spec(30.0, **NON_NEGATIVE, doc="simulated s a task may lack a robot")
    description: str = spec("")


@dataclass(frozen=True, kw_only=True)
class MarsParams:
    """Parameters of the seeded ``mars`` terrain generator."""

    relief: float = spec(2.0, **NON_NEGATIVE, doc="m, amplitude of the fractal relief")
    hurst: float = spec(0.8, min=0.0, max=1.0, min_exclusive=True, doc="relief roughness")
    craters: int = spec(6, min=0)
    crater_radius: tuple[float, ...] = spec((3.0, 12.0), length=2, **POSITIVE, doc="m, min max")
    crater_depth: float = spec(0.3, **NON_NEGATIVE, doc="depth / radius")
    boulders: int = spec(40, min=0)
    boulder_radius: tuple[float, ...] = spec((0.2, 0.8), length=2, **POSITIVE, doc="m, min max")
    boulder_height: float = spec(0.5, **NON_NEGATIVE, doc="m")


@dataclass(frozen=True, kw_only=True)
class TerrainSpec:
    """The ``[terrain]`` table: a generator with its size, or a file."""

    generator: str | None = spec(None, choices=("mars", "flat"))
    file: str | None = spec(None, doc=".npy or .npz, relative to the mission file")
    size: tuple[int, ...] = spec((128, 128), length=2, min=2, doc="rows, cols")
    resolution: float | None = spec(None, **POSITIVE, doc="m per cell")
    origin: tuple[float, ...] = spec((0.0, 0.0), length=2, doc="x, y of sample (0, 0)")
    mars: MarsParams = spec(factory=MarsParams)


@dataclass(frozen=True, kw_only=True)
class Zone:
    """A circle or polygon in world metres: prohibited space or a hidden obstacle."""

    id: str = spec(pattern=NAME)
    shape: str = spec(choices=("circle", "polygon"))
    center: tuple[float, ...] | None = spec(None, length=2)
    radius: float | None = spec(None, **POSITIVE)
    points: list[tuple[float, ...]] | None = spec(None, length=2)
    kind: str = spec("", doc="free text: minefield, quicksand, boulder field ...")


@dataclass(frozen=True, kw_only=True)
class PlannerSpec:
    """The ``[planner]`` table: cost weights (4) and safety margins (metres)."""

    alpha1: float = spec(1.0, **NON_NEGATIVE, doc="weight of energy")
    alpha2: float = spec(1.0, **NON_NEGATIVE, doc="weight of distance")
    epsilon: float = spec(0.5, **NON_NEGATIVE, doc="growth of prohibited space")
    tau: float = spec(0.3, **NON_NEGATIVE, doc="clearance from challenging terrain")
    delta: float = spec(1.0, **NON_NEGATIVE, doc="slow zone (v <= v_I) around prohibited space")
    roughness: str = spec("plane_residual", choices=("plane_residual", "variance"))
    corner_cutting: bool = spec(True)


@dataclass(frozen=True, kw_only=True)
class AllianceParams:
    """ALLIANCE parameters of one behaviour set (Parker 1998); times in seconds."""

    theta: float = spec(10.0, **POSITIVE, doc="activation threshold")
    delta_slow: float = spec(0.1, **NON_NEGATIVE, doc="impatience rate while a teammate works")
    delta_fast: float = spec(2.0, **POSITIVE, doc="impatience rate otherwise")
    phi: float = spec(60.0, **POSITIVE, doc="time a teammate is allowed on the task")
    psi: float = spec(30.0, **POSITIVE, doc="active time before yielding to a teammate")
    lambda_: float = spec(300.0, **POSITIVE, key="lambda", doc="active time before giving up")
    rho: float = spec(2.0, **POSITIVE, doc="activity broadcast rate, Hz")
    tau: float = spec(3.0, **POSITIVE, doc="silence after which a teammate counts as failed")


@dataclass(frozen=True, kw_only=True)
class RobotSpec:
    """One ``[[robots]]`` entry, with its ALLIANCE parameters resolved per set."""

    id: str = spec(pattern=NAME)
    model: str = spec()
    start: tuple[float, ...] = spec(length=3, doc="x, y, theta (rad)")
    behaviors: list[str] = spec(doc="behaviour sets this robot may run")
    alliance: dict[str, Any] = spec(factory=dict, doc="per behaviour set overrides")


@dataclass(frozen=True, kw_only=True)
class TaskSpec:
    """One ``[[tasks]]`` entry."""

    id: str = spec(pattern=NAME)
    behavior: str = spec()
    site: tuple[float, ...] | None = spec(None, length=2, doc="x, y where the work is")
    goal: tuple[float, ...] | None = spec(None, length=3, doc="x, y, theta to reach")
    points: list[tuple[float, ...]] | None = spec(None, length=2, doc="survey points")
    dump: tuple[float, ...] | None = spec(None, length=2, doc="haul: where to unload")
    source: str | None = spec(None, doc="haul: the excavate task whose spoil is moved")
    work: float = spec(1.0, **NON_NEGATIVE, doc="amount of work, behaviour's units")
    depends_on: list[str] = spec(factory=list)


@dataclass(frozen=True, kw_only=True)
class BusSpec:
    """The ``[bus]`` table: where mission control listens and robots connect (zenoh)."""

    control: str | None = spec(
        None, pattern=r"[a-z]+/.+", doc="endpoint, e.g. tcp/10.0.0.1:7500; cams run picks loopback"
    )
    multicast: bool = spec(False, doc="zenoh multicast scouting")


@dataclass(frozen=True, kw_only=True)
class MissionFile:
    """The whole file as written."""

    mission: MissionInfo = spec()
    terrain: TerrainSpec = spec()
    prohibited: list[Zone] = spec(factory=list)
    hidden_obstacles: list[Zone] = spec(factory=list)
    planner: PlannerSpec = spec(factory=PlannerSpec)
    alliance: AllianceParams = spec(factory=AllianceParams)
    robots: list[RobotSpec] = spec()
    tasks: list[TaskSpec] = spec()
    bus: BusSpec = spec(factory=BusSpec)


@dataclass(frozen=True, kw_only=True)
class Mission:
    """A validated mission: the file plus everything it refers to, resolved."""

    path: Path
    file: MissionFile
    models: dict[str, RobotModel]
    alliance: dict[str, dict[str, AllianceParams]] = field(repr=False)
    extent: tuple[float, float, float, float]

    @property
    def id(self) -> str:
        """Mission id, the zenoh key prefix ``cams/<id>/``."""
        return self.file.mission.id

    @property
    def robots(self) -> list[RobotSpec]:
        """Robot entries in file order."""
        return self.file.robots

    @property
    def tasks(self) -> list[TaskSpec]:
        """Task entries in file order."""
        return self.file.tasks

    def robot(self, robot_id: str) -> RobotSpec:
        """The robot entry with this id (KeyError if absent)."""
        for r in self.file.robots:
            if r.id == robot_id:
                return r
        raise KeyError(f"mission {self.id} has no robot {robot_id!r}")

    def model_of(self, robot_id: str) -> RobotModel:
        """The robot description of this robot."""
        return self.models[self.robot(robot_id).model]

    def terrain_file(self) -> Path | None:
        """Absolute path of the terrain file, if the terrain comes from one."""
        t = self.file.terrain
        return (self.path.parent / t.file).resolve() if t.file else None


def load_mission(path: str | Path) -> Mission:
    """Load and validate a mission file; raise ValidationError with every problem."""
    path = Path(path)
    problems = Problems(path)
    table = read_toml(path, problems)
    if table is None:
        problems.raise_if_any()
    sections = _load_sections(table, problems)
    terrain, robots, tasks = sections.get("terrain"), sections.get("robots"), sections.get("tasks")
    extent = _check_terrain(terrain, path, problems) if terrain else None
    zones: list[tuple[str, Zone]] = []
    for group in ("prohibited", "hidden_obstacles"):
        zones += [(f"{group}[{i}]", z) for i, z in enumerate(sections.get(group) or [])]
    for where, zone in zones:
        _check_zone(zone, where, problems)
    _check_unique([z.id for _, z in zones], "zone", problems, [w for w, _ in zones])
    models = _check_robots(robots, path, problems, extent) if robots is not None else {}
    alliance = sections.get("alliance")
    resolved = _resolve_alliance(robots, alliance, problems) if robots and alliance else {}
    if tasks is not None:
        _check_tasks(tasks, robots, problems, extent)
    problems.raise_if_any()
    mf = MissionFile(**sections)
    assert extent is not None
    return Mission(path=path, file=mf, models=models, alliance=resolved, extent=extent)


def _load_sections(table: dict[str, Any], problems: Problems) -> dict[str, Any]:
    """Load each top-level table on its own, so one bad section hides no other problem."""
    fields = {f.name: f for f in dataclasses.fields(MissionFile)}
    for key in table:
        if key not in fields:
            problems.add(key, f"unknown key (expected one of: {', '.join(fields)})")
    loaded: dict[str, Any] = {}
    for name, f in fields.items():
        if name not in table:
            if f.default_factory is not dataclasses.MISSING:
                loaded[name] = f.default_factory()
            else:
                hint = f"[[{name}]] entries" if name in ("robots", "tasks") else f"a [{name}] table"
                problems.add(name, f"missing required key ({hint})")
            continue
        good, value = load_field(MissionFile, name, table[name], problems)
        if good:
            loaded[name] = value
    return loaded


def _check_terrain(
    t: TerrainSpec, path: Path, problems: Problems
) -> tuple[float, float, float, float] | None:
    """Validate the terrain source; return its extent (xmin, ymin, xmax, ymax)."""
    if (t.generator is None) == (t.file is None):
        problems.add("terrain", "expected exactly one of 'generator' or 'file'")
        return None
    resolution = t.resolution
    if t.file is not None:
        shape, file_res = _terrain_file_header(path.parent / t.file, problems)
        if shape is None:
            return None
        if file_res is not None:
            if resolution is not None and not math.isclose(resolution, file_res):
                problems.add("terrain.resolution", f"the .npz says {file_res:g}; drop one")
            resolution = file_res
        rows, cols = shape
    else:
        rows, cols = t.size
    if resolution is None:
        problems.add("terrain.resolution", "missing required key (m per cell, > 0)")
        return None
    x0, y0 = t.origin
    return (x0, y0, x0 + (cols - 1) * resolution, y0 + (rows - 1) * resolution)


def _terrain_file_header(file: Path, problems: Problems) -> tuple[tuple[int, int] | None, Any]:
    """Shape (and, for .npz, resolution) of a terrain file, without trusting it."""
    if file.suffix not in (".npy", ".npz"):
        problems.add("terrain.file", f"expected a .npy or .npz file, found {file.name!r}")
        return None, None
    if not file.is_file():
        problems.add("terrain.file", f"file not found: {file}")
        return None, None
    try:
        if file.suffix == ".npy":
            shape, res = np.load(file, mmap_mode="r").shape, None
        else:
            with np.load(file) as data:
                if "elevation" not in data or "resolution" not in data:
                    problems.add("terrain.file", "expected keys 'elevation' and 'resolution'")
                    return None, None
                shape, res = data["elevation"].shape, float(data["resolution"])
                if not res > 0:
                    problems.add("terrain.file", f"expected resolution > 0, found {res:g}")
                    return None, None
    except (OSError, ValueError) as exc:
        problems.add("terrain.file", f"not a readable numpy file: {exc}")
        return None, None
    if len(shape) != 2 or min(shape) < 2:
        problems.add("terrain.file", f"expected a 2-D elevation grid, found shape {shape}")
        return None, None
    return (int(shape[0]), int(shape[1])), res


def _check_zone(zone: Zone, where: str, problems: Problems) -> None:
    if zone.shape == "circle":
        if zone.center is None or zone.radius is None:
            problems.add(where, "a circle needs 'center' and 'radius'")
        if zone.points is not None:
            problems.add(f"{where}.points", "a circle takes 'center' and 'radius', not points")
    else:
        if zone.points is None or len(zone.points) < 3:
            problems.add(f"{where}.points", "a polygon needs at least 3 points [x, y]")
        if zone.center is not None or zone.radius is not None:
            problems.add(where, "a polygon takes 'points', not center/radius")


def _check_unique(ids: list[str], what: str, problems: Problems, places: list[str]) -> None:
    seen: dict[str, str] = {}
    for ident, place in zip(ids, places, strict=True):
        if ident in seen:
            problems.add(f"{place}.id", f"duplicate {what} id {ident!r} (first at {seen[ident]})")
        else:
            seen[ident] = place


def _inside(point: tuple[float, ...], extent: tuple[float, float, float, float] | None) -> bool:
    if extent is None:
        return True  # the terrain problem is already reported
    x, y = point[0], point[1]
    return extent[0] <= x <= extent[2] and extent[1] <= y <= extent[3]


def _extent_text(extent: tuple[float, float, float, float]) -> str:
    return f"x in [{extent[0]:g}, {extent[2]:g}], y in [{extent[1]:g}, {extent[3]:g}]"


def _check_robots(
    robots: list[RobotSpec], path: Path, problems: Problems, extent: Any
) -> dict[str, RobotModel]:
    places = [f"robots[{i}]" for i in range(len(robots))]
    _check_unique([r.id for r in robots], "robot", problems, places)
    if not robots:
        problems.add("robots", "expected at least one robot")
    known_models = available_models(path)
    behaviors = sorted(installed_behaviors())
    models: dict[str, RobotModel] = {}
    for place, robot in zip(places, robots, strict=True):
        if robot.model not in known_models:
            listing = ", ".join(sorted(known_models)) or "none"
            problems.add(
                f"{place}.model", f"unknown robot model {robot.model!r} (available: {listing})"
            )
        elif robot.model not in models:
            try:
                models[robot.model] = load_robot_model(known_models[robot.model])
            except ValidationError as exc:
                for line in exc.problems:
                    problems.add(f"{place}.model", f"robot description is invalid: {line}")
        if not _inside(robot.start, extent):
            problems.add(
                f"{place}.start",
                f"expected a pose on the terrain "
                f"({_extent_text(extent)}), found {list(robot.start)}",
            )
        if not robot.behaviors:
            problems.add(f"{place}.behaviors", "expected at least one behaviour set")
        for j, name in enumerate(robot.behaviors):
            if name not in behaviors:
                problems.add(f"{place}.behaviors[{j}]", _unknown_behavior(name, behaviors))
    return models


def _unknown_behavior(name: str, installed: list[str]) -> str:
    return f"unknown behaviour {name!r} (installed: {', '.join(installed) or 'none'})"


def _resolve_alliance(
    robots: list[RobotSpec], defaults_: AllianceParams, problems: Problems
) -> dict[str, dict[str, AllianceParams]]:
    """Per robot, per behaviour set: mission defaults overlaid with the robot's overrides."""
    defaults = {
        (f.metadata.get("key") or f.name): getattr(defaults_, f.name)
        for f in dataclasses.fields(AllianceParams)
    }
    resolved: dict[str, dict[str, AllianceParams]] = {}
    for i, robot in enumerate(robots):
        per_set: dict[str, AllianceParams] = {}
        for name, override in robot.alliance.items():
            where = f"robots[{i}].alliance.{name}"
            if name not in robot.behaviors:
                problems.add(
                    where,
                    f"overrides a behaviour set the robot does not list "
                    f"(its sets: {', '.join(robot.behaviors)})",
                )
                continue
            if not isinstance(override, dict):
                problems.add(where, "expected a table of ALLIANCE parameters")
                continue
            params = load(AllianceParams, {**defaults, **override}, where, problems)
            if params is not None:
                per_set[name] = params
        resolved[robot.id] = {b: per_set.get(b, defaults_) for b in robot.behaviors}
    return resolved


def _check_tasks(
    tasks: list[TaskSpec], robots: list[RobotSpec] | None, problems: Problems, extent: Any
) -> None:
    places = [f"tasks[{i}]" for i in range(len(tasks))]
    _check_unique([t.id for t in tasks], "task", problems, places)
    if not tasks:
        problems.add("tasks", "expected at least one task")
    behaviors = sorted(installed_behaviors())
    offered = {b for r in robots or [] for b in r.behaviors}
    ids = {t.id for t in tasks}
    for place, task in zip(places, tasks, strict=True):
        if task.behavior not in behaviors:
            problems.add(f"{place}.behavior", _unknown_behavior(task.behavior, behaviors))
        elif robots is not None and task.behavior not in offered:
            problems.add(f"{place}.behavior", f"no robot lists behaviour {task.behavior!r}")
        else:
            _check_required(task, place, problems)
        for key in ("site", "goal", "dump"):
            point = getattr(task, key)
            if point is not None and not _inside(point, extent):
                problems.add(
                    f"{place}.{key}",
                    f"expected a point on the terrain "
                    f"({_extent_text(extent)}), found {list(point)}",
                )
        for j, point in enumerate(task.points or []):
            if not _inside(point, extent):
                problems.add(
                    f"{place}.points[{j}]",
                    f"expected a point on the terrain "
                    f"({_extent_text(extent)}), found {list(point)}",
                )
        for j, dep in enumerate(task.depends_on):
            if dep not in ids:
                problems.add(f"{place}.depends_on[{j}]", f"unknown task id {dep!r}")
            elif dep == task.id:
                problems.add(f"{place}.depends_on[{j}]", "a task cannot depend on itself")
        if task.source is not None and task.source not in ids:
            problems.add(f"{place}.source", f"unknown task id {task.source!r}")
    cycle = _find_cycle({t.id: [d for d in t.depends_on if d in ids and d != t.id] for t in tasks})
    if cycle:
        first = next(i for i, t in enumerate(tasks) if t.id == cycle[0])
        problems.add(
            f"tasks[{first}].depends_on", f"dependency cycle: {' -> '.join(cycle + [cycle[0]])}"
        )


def _check_required(task: TaskSpec, place: str, problems: Problems) -> None:
    """The task keys its behaviour's ``requires`` names (e.g. haul: site, dump, source)."""
    try:
        cls = load_behavior(task.behavior)
    except Exception as exc:  # a broken plug-in is the mission's problem, not a crash
        problems.add(
            f"{place}.behavior",
            f"behaviour {task.behavior!r} cannot be loaded: {type(exc).__name__}: {exc}",
        )
        return
    for key in cls.requires:
        if key not in TaskSpec.__dataclass_fields__:
            problems.add(
                f"{place}.behavior",
                f"behaviour {task.behavior!r} requires {key!r}, which is no task key",
            )
        elif getattr(task, key) is None:
            problems.add(f"{place}.{key}", f"behaviour {task.behavior!r} needs {key!r}")


def _find_cycle(graph: dict[str, list[str]]) -> list[str] | None:
    """One dependency cycle as a list of ids, or None (iterative DFS)."""
    state: dict[str, int] = {}  # 1 = on the stack, 2 = done
    for root in graph:
        if state.get(root):
            continue
        stack: list[tuple[str, int]] = [(root, 0)]
        trail: list[str] = []
        while stack:
            node, i = stack.pop()
            if i == 0:
                state[node] = 1
                trail.append(node)
            children = graph[node]
            if i < len(children):
                stack.append((node, i + 1))
                child = children[i]
                if state.get(child) == 1:
                    return trail[trail.index(child) :]
                if not state.get(child):
                    stack.append((child, 0))
            else:
                state[node] = 2
                trail.pop()
    return None
