"""Task-time estimates before a mission runs: each robot at its start, on its prior map.

``cams validate`` warns with them when a fixed ``phi`` is shorter than a task
takes, and the allocation benchmark uses them as task durations. The robot
handle here is the robot node's without body or bus: it stands at its start
pose, knows no progress, and its navigator plans on the prior site maps.
"""

from __future__ import annotations

from typing import Any

from cams.config.mission import Mission
from cams.config.registry import load_behavior
from cams.motion.navigation import Navigator
from cams.team.behavior import Pose, RobotIdentity
from cams.world.site import site_maps
from cams.world.terrain import CellLookup, terrain_from_mission


class StandingRobot(RobotIdentity):
    """A :class:`cams.team.behavior.RobotHandle` that stands at its start and never moves."""

    def __init__(self, mission: Mission, robot_id: str, terrain: Any = None):
        self._mission, self._id = mission, robot_id
        self._model = mission.model_of(robot_id)
        terrain = terrain if terrain is not None else terrain_from_mission(mission)
        self.prior = site_maps(mission, self._model, include_hidden=False, terrain=terrain)
        self.grid = CellLookup(terrain)
        self._navigator = Navigator(self._model, self.prior, mission.file.planner)

    @property
    def time(self) -> float:
        """Always the mission start."""
        return 0.0

    @property
    def pose(self) -> Pose:
        """The start pose."""
        return tuple(self._mission.robot(self._id).start)  # type: ignore[return-value]

    def drive(self, wheel_left: float, wheel_right: float) -> None:
        """Never moves."""

    def task_progress(self, task_id: str) -> float:
        """Nothing is done before the mission."""
        return 0.0

    def roughness_at(self, x: float, y: float) -> float:
        """Prior-map roughness at the nearest sample."""
        return float(self.prior.roughness[self.grid.cell(x, y)])

    def emit(self, kind: str, **fields: Any) -> None:
        """No bus: events go nowhere."""


def start_estimates(mission: Mission) -> dict[tuple[str, str], float]:
    """(robot, task) → seconds that robot needs for the whole task from its start pose.

    Only the pairs the robot can do (its behaviour sets); each robot estimates
    itself with its behaviours' ``estimate``.
    """
    terrain = terrain_from_mission(mission)
    classes = {t.behavior: load_behavior(t.behavior) for t in mission.tasks}
    out: dict[tuple[str, str], float] = {}
    for r in mission.robots:
        tasks = [t for t in mission.tasks if t.behavior in r.behaviors]
        if not tasks:
            continue
        robot = StandingRobot(mission, r.id, terrain)
        for task in tasks:
            behavior = classes[task.behavior]()
            behavior.setup(robot)
            out[(r.id, task.id)] = float(behavior.estimate(task, robot.pose, robot.model))
    return out


def phi_warnings(mission: Mission) -> list[str]:
    """One line per task whose fixed ``phi`` (``adaptive = false``) is shorter than it takes.

    The task's longest estimate over the robots that may do it against the
    shortest fixed phi of those that would watch it: such a watcher grows
    impatient before the holder can finish.
    """
    estimates = start_estimates(mission)
    lines = []
    for task in mission.tasks:
        fixed = [
            params.phi
            for r in mission.robots
            if (params := mission.alliance[r.id].get(task.behavior)) and not params.adaptive
        ]
        times = [(s, r) for (r, t), s in estimates.items() if t == task.id]
        if not fixed or not times:
            continue
        (seconds, robot), phi = max(times), min(fixed)
        if seconds > phi:
            lines.append(
                f"warning: task {task.id}: estimated {seconds:.0f} s for {robot} exceeds "
                f"phi {phi:g} s with adaptive = false; teammates will take it over "
                "before it can finish (raise phi or set adaptive = true)"
            )
    return lines
