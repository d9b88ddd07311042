"""Test a behaviour without zenoh: a robot handle with the real planner and body, stepped by hand.

A plug-in's tests need a robot that moves as a mission's would, but not the
processes and the bus of ``cams run``. :class:`SimRobot` is a
:class:`cams.behavior.RobotHandle` for one robot of a validated mission: the
real PP (:class:`cams.motion.navigation.Navigator`) on that robot's prior map,
and the seeded simulated body (:class:`cams.world.sim.Body`) it drives, with
the body's measured (noisy) pose. It is alone: no teammate, no traffic, no
battery. :func:`run_task` is the robot node's loop for one task: ``start``,
``step`` and the body at the model's control rate until SUCCESS, FAILURE or a
time limit, then ``stop`` with its reason::

    from cams.testing import SimRobot, run_task

    robot = SimRobot(load_mission("missions/drill.toml"), "r1")
    outcome = run_task(robot, "drill-1")
    assert outcome.status is Status.SUCCESS and robot.events[-1][0] == "drilled"
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from cams.config.mission import Mission, TaskSpec
from cams.config.registry import load_behavior
from cams.motion.navigation import Navigator
from cams.runtime.lifecycle import call_stop
from cams.team.behavior import Behavior, Pose, RobotIdentity, Status, StepResult
from cams.world.sim import Body
from cams.world.site import site_maps
from cams.world.terrain import terrain_from_mission


class SimRobot(RobotIdentity):
    """One mission robot with its real PP and simulated body, in this process and alone.

    ``events`` lists what its behaviours emitted, as (kind, fields) with the
    task and time added; ``progress`` is every task's progress as this robot
    knows it (set ``robot.progress[task] = p`` to stand for teammates' work).
    """

    def __init__(self, mission: Mission, robot_id: str, *, seed: int = 1):
        self._mission, self._id = mission, robot_id
        self._model = mission.model_of(robot_id)
        self.prior = site_maps(
            mission, self._model, include_hidden=False, terrain=terrain_from_mission(mission)
        )
        self._navigator = Navigator(self._model, self.prior, mission.file.planner)
        start: Pose = tuple(mission.robot(robot_id).start)  # type: ignore[assignment]
        self.body = Body(self._model, start, seed=seed)
        self._time = 0.0
        self._pose = self.body.measured_pose()
        self.wheels = (0.0, 0.0)
        self.progress: dict[str, float] = {}
        self.events: list[tuple[str, dict[str, Any]]] = []

    @property
    def time(self) -> float:
        """Simulated seconds since the start."""
        return self._time

    @property
    def pose(self) -> Pose:
        """The body's measured (noisy) pose; ``body.pose`` is the true one."""
        return self._pose

    def drive(self, wheel_left: float, wheel_right: float) -> None:
        """Wheel rates (rad/s) held until the next call."""
        self.wheels = (float(wheel_left), float(wheel_right))

    def task_progress(self, task_id: str) -> float:
        """What this robot knows of a task's progress (its own work, or what a test set)."""
        return self.progress.get(task_id, 0.0)

    def roughness_at(self, x: float, y: float) -> float:
        """Prior-map roughness (m) at the nearest sample."""
        return float(self.prior.at(self.prior.roughness, x, y))

    def emit(self, kind: str, **fields: Any) -> None:
        """Keep the event, with the robot's time."""
        self.events.append((kind, {"t": self._time, **fields}))

    def advance(self, dt: float) -> None:
        """Drive the body ``dt`` seconds at the last wheel command; sense its pose again."""
        x, y, _ = self.body.pose
        self.body.step(*self.wheels, dt, roughness=self.roughness_at(x, y))
        self._time += dt
        self._pose = self.body.measured_pose()


@dataclass
class Outcome:
    """How one task's run ended: its last status and progress, when, and every step result."""

    status: Status
    progress: float
    t: float
    reason: str  # what ``stop`` was told: done, failed, or shutdown at the time limit
    results: list[tuple[float, StepResult]] = field(default_factory=list, repr=False)


def run_task(
    robot: SimRobot,
    task: str | TaskSpec,
    behavior: Behavior | None = None,
    *,
    t_max: float = 600.0,
    progress: float = 0.0,
) -> Outcome:
    """Run ``task`` (an id, or a TaskSpec) on ``robot`` as a robot node would, alone.

    The behaviour is the task's (loaded through its entry point and set up on
    ``robot``) unless one is given. It is stepped at the model's control rate
    until it returns SUCCESS or FAILURE, or until ``t_max`` simulated seconds
    (then ``stop("shutdown")``); ``applicable`` is not asked.
    """
    spec = task if isinstance(task, TaskSpec) else _task(robot.mission, task)
    if behavior is None:
        behavior = load_behavior(spec.behavior)()
        behavior.setup(robot)
    behavior.start(spec, progress)
    dt = 1.0 / robot.model.tracking.control_rate
    results: list[tuple[float, StepResult]] = []
    result = StepResult(Status.RUNNING, progress)
    while robot.time < t_max - 1e-9 and result.status is Status.RUNNING:
        result = behavior.step(dt)
        results.append((robot.time, result))
        robot.progress[spec.id] = max(robot.task_progress(spec.id), result.progress)
        robot.advance(dt)
    reason = {Status.SUCCESS: "done", Status.FAILURE: "failed"}.get(result.status, "shutdown")
    call_stop(behavior, reason)  # a behaviour of before reasons: stop()
    return Outcome(result.status, result.progress, robot.time, reason, results)


def _task(mission: Mission, task_id: str) -> TaskSpec:
    for t in mission.tasks:
        if t.id == task_id:
            return t
    known = ", ".join(t.id for t in mission.tasks)
    raise KeyError(f"mission {mission.id} has no task {task_id!r} (its tasks: {known})")
