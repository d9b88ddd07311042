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

from cams.config import georef
from cams.config import mission_checks as checks
from cams.config.alliance import AllianceParams, resolve_alliance
from cams.config.chargers import Charger, check_chargers
from cams.config.drivers import DEFAULT as DEFAULT_DRIVER
from cams.config.drivers import check_clock, resolve_driver
from cams.config.geotiff import is_geotiff
from cams.config.hooks import check_hooks
from cams.config.params import capabilities_of, load_capabilities
from cams.config.registry import behavior_classes, driver_classes
from cams.config.robot_model import RobotModel, available_models, load_robot_model
from cams.config.schema import (
    NON_NEGATIVE,
    POSITIVE,
    Problems,
    ValidationError,
    load_field,
    read_toml,
    spec,
)
from cams.config.tasks import (
    TaskSpec,
    check_idle,
    check_tasks,
    check_unique,
    lift_misplaced_params,
    off_terrain,
    unknown_behavior,
)
from cams.config.terrain_file import TerrainFileError, read_terrain_file

__all__ = ["Mission", "MissionFile", "RobotSpec", "TaskSpec", "load_mission"]

NAME = r"[A-Za-z0-9_-]+"  # ids become zenoh key-expression chunks


@dataclass(frozen=True, kw_only=True)
class MissionInfo:
    """The ``[mission]`` table."""

    id: str = spec(pattern=NAME)
    seed: int = spec(0, min=0)
    time_limit: float = spec(600.0, **POSITIVE, doc="simulated seconds")
    speed: float = spec(50.0, **POSITIVE, doc="simulated seconds per wall second")
    tick: float = spec(0.1, **POSITIVE, doc="simulated seconds per clock tick")
    clock: str = spec(
        "lockstep",
        choices=("lockstep", "wall"),
        doc="lockstep: control's clock, deterministic; wall: each robot's own, paced by speed",
    )
    lost_link: str = spec(
        "hold",
        choices=("hold", "resume"),
        doc="wall clock, a robot that heard nobody: hold until released, or resume with the link",
    )
    lost_link_timeout: float = spec(2.0, **POSITIVE, doc="wall s")
    stranded_grace: float = spec(30.0, **NON_NEGATIVE, doc="simulated s a task may lack a robot")
    step_budget: float = spec(1.0, **POSITIVE, doc="wall s a behaviour's step may take (told)")
    end: str = spec(
        "all_done",
        choices=("all_done", "open"),
        doc="all_done: ends when every task has; open: runs until cams mission end",
    )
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
    file: str | None = spec(None, doc=".npy, .npz or GeoTIFF (.tif), relative to the mission")
    band: int = spec(1, min=1, doc="GeoTIFF: the band of elevations")
    frame: str = spec(
        "local",
        choices=("local", "crs"),
        doc="GeoTIFF: metres from its lower-left sample, or its CRS's coordinates",
    )
    nodata: float | None = spec(None, doc="GeoTIFF: the no-data value, where the file has none")
    size: tuple[int, ...] = spec((128, 128), length=2, min=2, doc="rows, cols")
    resolution: float | None = spec(None, min=1e-6, max=1e6, doc="m per cell")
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
class RobotSpec:
    """One ``[[robots]]`` entry, with its ALLIANCE parameters resolved per set."""

    id: str = spec(pattern=NAME)
    model: str = spec()
    start: tuple[float, ...] = spec(length=3, doc="x, y, theta (rad)")
    behaviors: list[str] = spec(doc="behaviour sets this robot may run")
    alliance: dict[str, Any] = spec(factory=dict, doc="per behaviour set overrides")
    driver: Any = spec(
        DEFAULT_DRIVER, doc='the body: a driver name, or [robots.driver] with name = "..."'
    )
    charge: float | None = spec(
        None, min=0.0, max=1.0, doc="state of charge at the start (a [battery] model's; 1)"
    )
    spare: bool = spec(False, doc="an idle spare: it may have no task it can do")


@dataclass(frozen=True, kw_only=True)
class BusSpec:
    """The ``[bus]`` table: where mission control listens and robots connect (zenoh)."""

    control: str | None = spec(
        None, pattern=r"[a-z]+/.+", doc="endpoint, e.g. tcp/10.0.0.1:7500; cams run picks loopback"
    )
    routers: list[str] = spec(
        factory=list, doc="endpoints of `cams router` processes every process connects to"
    )
    multicast: bool = spec(False, doc="zenoh multicast scouting")
    security: str | None = spec(None, doc="cams secure init directory, relative to the file")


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
    chargers: list[Charger] = spec(factory=list)
    bus: BusSpec = spec(factory=BusSpec)


@dataclass(frozen=True, kw_only=True)
class Mission:
    """A validated mission: the file plus everything it refers to, resolved."""

    path: Path
    file: MissionFile
    models: dict[str, RobotModel]
    alliance: dict[str, dict[str, AllianceParams]] = field(repr=False)
    extent: tuple[float, float, float, float]
    #: Robot id → capability name → its table, typed where a behaviour declares it.
    capabilities: dict[str, dict[str, Any]] = field(default_factory=dict, repr=False)
    warnings: tuple[str, ...] = ()  # e.g. a zone wholly off the terrain
    #: The file's tables as read: tasks added at run time are validated with them
    #: (:func:`cams.config.dispatch.with_tasks`).
    table: dict[str, Any] = field(default_factory=dict, repr=False, compare=False)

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
    if table is None:  # read_toml recorded why
        raise ValidationError(problems.lines)
    return validate_table(path, table, problems)


def validate_table(path: Path, read: dict[str, Any], problems: Problems) -> Mission:
    """The mission of the tables ``read`` from ``path``; ValidationError with every problem."""
    table = read
    classes = behavior_classes()
    if "tasks" in table:
        table = {**table, "tasks": lift_misplaced_params(table["tasks"], classes, problems)}
    table, geo = georef.resolve(table, path, Zone, problems)  # GeoJSON points and zones
    sections = _load_sections(table, problems)
    sections.update(geo.loaded)
    terrain, robots, tasks = sections.get("terrain"), sections.get("robots"), sections.get("tasks")
    shape, extent = _check_terrain(terrain, path, problems) if terrain else (None, None)
    if terrain is not None and not checks.check_terrain_ranges(terrain, problems):
        extent = None  # far off already said; the extent would only say it again
    if extent is not None and not checks.check_extent(extent, problems):
        extent = None
    zones: list[tuple[str, Zone]] = []
    for group in ("prohibited", "hidden_obstacles"):
        zones += geo.placed(group, sections.get(group) or [], extent, problems)
    for where, zone in zones:
        checks.check_zone(zone, where, extent, problems)
    check_unique([z.id for _, z in zones], "zone", problems, [w for w, _ in zones])
    models: dict[str, RobotModel] = {}
    capabilities: dict[str, dict[str, Any]] = {}
    if robots is not None:
        models, capabilities = _check_robots(robots, path, classes, problems, extent)
        sections["robots"] = robots = _check_drivers(robots, sections.get("mission"), problems)
    alliance = sections.get("alliance")
    resolved = resolve_alliance(robots, alliance, problems) if robots and alliance else {}
    if tasks is not None:
        offered = {b for r in robots for b in r.behaviors} if robots is not None else None
        sections["tasks"] = check_tasks(tasks, offered, classes, problems, extent)
        if robots is not None:
            check_hooks(sections["tasks"], robots, models, capabilities, classes, problems)
            info = sections.get("mission")
            if info is None or info.end != "open":  # in an open mission robots may wait for work
                check_idle(robots, tasks, problems)
    check_chargers(sections.get("chargers") or [], robots or [], models, extent, problems)
    checks.check_budgets(sections.get("mission"), terrain, shape, robots or [], models, problems)
    if "bus" in sections:
        checks.check_routers(sections["bus"], problems)
    problems.raise_if_any()
    mf = MissionFile(**sections)
    assert extent is not None
    return Mission(
        path=path,
        file=mf,
        models=models,
        alliance=resolved,
        extent=extent,
        capabilities=capabilities,
        warnings=tuple(problems.warnings),
        table=read,
    )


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


def _check_terrain(t: TerrainSpec, path: Path, problems: Problems) -> tuple[Any, Any]:
    """Validate the terrain source; return its (rows, cols) and extent (xmin, ymin, xmax, ymax).

    A file's header is checked against the budgets before its data is read; a
    generator's size is checked by :func:`cams.config.mission_checks.check_budgets`.
    """
    if (t.generator is None) == (t.file is None):
        problems.add("terrain", "expected exactly one of 'generator' or 'file'")
        return None, None
    if t.file is not None and is_geotiff(t.file):
        return georef.check_dem_terrain(t, path.parent, problems)
    georef.check_plain_terrain(t, problems)
    resolution = t.resolution
    if t.file is not None:
        shape, file_res = _terrain_file_header(path.parent / t.file, problems)
        if shape is None:
            return None, None
        if file_res is not None:
            if resolution is not None and not math.isclose(resolution, file_res):
                problems.add("terrain.resolution", f"the .npz says {file_res:g}; drop one")
            resolution = file_res
        rows, cols = shape
    else:
        rows, cols = t.size
    if resolution is None:
        problems.add("terrain.resolution", "missing required key (m per cell, > 0)")
        return (rows, cols), None
    x0, y0 = t.origin
    return (rows, cols), (x0, y0, x0 + (cols - 1) * resolution, y0 + (rows - 1) * resolution)


def _terrain_file_header(file: Path, problems: Problems) -> tuple[tuple[int, int] | None, Any]:
    """Shape (and, for .npz, resolution) of a terrain file, read within the budgets."""
    try:
        found = read_terrain_file(file)
    except TerrainFileError as exc:
        problems.add("terrain.file", str(exc))
        return None, None
    rows, cols = found.elevation.shape
    return (int(rows), int(cols)), found.resolution


def _check_drivers(robots: list[RobotSpec], info: Any, problems: Problems) -> list[RobotSpec]:
    """Each robot with its driver typed; a real body's needs of the clock checked."""
    classes = driver_classes()
    typed, chosen = [], []
    for i, robot in enumerate(robots):
        driver = resolve_driver(robot.driver, f"robots[{i}]", classes, problems)
        if driver is not None:
            chosen.append((f"robots[{i}]", driver))
            robot = dataclasses.replace(robot, driver=driver)
        typed.append(robot)
    if info is not None:
        check_clock(chosen, classes, info.clock, info.speed, problems)
    return typed


def _check_robots(
    robots: list[RobotSpec],
    path: Path,
    classes: dict[str, type | str],
    problems: Problems,
    extent: Any,
) -> tuple[dict[str, RobotModel], dict[str, dict[str, Any]]]:
    """The robot models by name, and each robot's capabilities its behaviours need."""
    places = [f"robots[{i}]" for i in range(len(robots))]
    check_unique([r.id for r in robots], "robot", problems, places)
    if not robots:
        problems.add("robots", "expected at least one robot")
    known_models = available_models(path)
    behaviors = sorted(classes)
    models: dict[str, RobotModel] = {}
    capabilities: dict[str, dict[str, Any]] = {}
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
        text = off_terrain(robot.start, extent, "pose")
        if text:
            problems.add(f"{place}.start", text)
        if not robot.behaviors:
            problems.add(f"{place}.behaviors", "expected at least one behaviour set")
        for j, name in enumerate(robot.behaviors):
            if name not in behaviors:
                problems.add(f"{place}.behaviors[{j}]", unknown_behavior(name, behaviors))
        model = models.get(robot.model)
        if model is not None:
            needs = [
                (j, name, capabilities_of(cls))
                for j, name in enumerate(robot.behaviors)
                if isinstance(cls := classes.get(name), type)
            ]
            capabilities[robot.id] = load_capabilities(
                robot.id, place, model, known_models[robot.model], needs, problems
            )
    return models, capabilities
