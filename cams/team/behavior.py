"""Behaviour plug-ins: the base class, the robot handle they use, and the registry.

A behaviour is what one ALLIANCE behaviour set runs on a robot. A behaviour set
is one task of the mission that the robot may do, so the robot node makes one
behaviour instance per such task (``cls()`` then ``setup(robot)``); several
instances of one class may exist, each for its own task, and at most one is
active at a time. Its lifecycle, in the order a robot node calls it:

``setup(robot)``
    Once, when the robot node starts: keep the :class:`RobotHandle`, load what
    you need. No motion yet.
``applicable(task)``
    At ALLIANCE ticks, for the engine's sensory feedback: True while the task
    still needs doing and its preconditions hold (dependencies done, material
    available). Asked every tick unless another set is active (a suppressed
    set's feedback is not read). Must be cheap and must not move the robot.
``start(task, progress)``
    When ALLIANCE activates the set. ``progress`` (0..1) is what the team has
    already done (heard with the activity broadcasts), so a takeover resumes
    instead of restarting.
``step(dt)``
    Every control step while active: read ``robot.time`` and ``robot.pose``,
    command the wheels with ``robot.drive`` for the next ``dt`` seconds, and
    return a :class:`StepResult` (status and the task's progress 0..1).
    ``SUCCESS`` means the task is done (progress 1); ``FAILURE`` means this
    robot cannot go on with it (for instance no path) — the behaviour then
    reports ``applicable() == False`` so ALLIANCE lets a teammate have it.
``estimate(task, pose, model) -> seconds``
    Any time, for any robot model: how long a robot of ``model`` standing at
    ``pose`` would take to finish ``task`` from the team's best-known progress.
    L-ALLIANCE (:mod:`cams.team.alliance`) sets a claimant's patience (phi) and
    its own (lambda) from it, and picks among ready sets by it. Must not move
    the robot or change the behaviour's state. The default (below) suits
    behaviours that drive to their task's places and work ``work`` seconds.
``stop(reason)``
    When ALLIANCE deactivates the set (``preempted``: acquiescence, give-up,
    another set won, feedback gone; ``canceled`` by the operator), after
    ``SUCCESS``/``FAILURE`` (``done``/``failed``) or when the robot ends
    (``shutdown``). Leave the robot standing (``robot.drive(0, 0)``); ``step`` is
    not called again until a new ``start``. A raising call or an overlong step is
    told as an event (:mod:`cams.runtime.lifecycle`).

What a behaviour brings of its own configuration (:mod:`cams.config.params`):
``requires``/``accepts`` pick the task's location keys (``site``, ``goal``),
``Params`` is the dataclass of its task parameters (read typed as
``task.params``, or ``self.params`` once started) and ``capabilities`` what its
robot must have (read typed with :meth:`Behavior.capability`).

Behaviours are found through the entry-point group ``cams.behaviors``
(:mod:`cams.config.registry`); a mission names them by entry-point name, so a
third-party package adds one with no change to CAMS. Plug-ins import these names
from :mod:`cams.behavior`, the stable path.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Callable, Iterator, KeysView, Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar, Protocol, runtime_checkable

import numpy as np

from cams.config.params import NoParams, task_points
from cams.motion.traffic import MARGIN, ring_points
from cams.team.legs import Legs
from cams.team.tally import add, tally
from cams.team.views import MapView, Teammate
from cams.world.energy import RollingEnergy, flat_energy
from cams.world.kinematics import wheel_speeds

if TYPE_CHECKING:
    from cams.config.hooks import CapableRobot, Problem
    from cams.config.mission import Mission, TaskSpec
    from cams.config.robot_model import RobotModel

Pose = tuple[float, float, float]  # x, y (m, world frame), theta (rad from +x)


def straight_time(model: RobotModel, a: Sequence[float], b: Sequence[float]) -> float:
    """Seconds to cover the straight line from ``a`` to ``b`` at the model's top speed."""
    return math.dist(a[:2], b[:2]) / model.limits.v_max


class Status(enum.Enum):
    """What a behaviour's step reports."""

    RUNNING = "running"
    SUCCESS = "success"
    FAILURE = "failure"


@dataclass(frozen=True)
class StepResult:
    """Status and progress (0..1 of the task's work) after one step."""

    status: Status
    progress: float


@runtime_checkable
class Navigation(Protocol):
    """The part of ``cams.motion.navigation.Navigator`` (PP) that behaviours use.

    PP for one robot on its prior map: plan, generate a trajectory, track it.
    """

    def go_to(self, pose: Pose, goal: tuple[float, ...], t: float) -> Any:
        """Plan from ``pose`` to ``goal`` ((x, y) or (x, y, theta)) starting at time ``t``.

        Returns the Trajectory (it has ``.duration`` in seconds); raises
        ``cams.planning.NoPath`` (a ValueError) when no path reaches the goal.
        """

    def step(self, t: float, measured_pose: Pose, dt: float) -> tuple[float, float]:
        """Wheel speeds (left, right, rad/s) to hold for the next ``dt`` seconds."""

    def arrived(self, t: float, pose: Pose) -> bool:
        """Whether the robot has reached the goal of the last ``go_to``."""

    def stop(self, t: float) -> None:
        """Insert a stop segment at time ``t`` (ramp down within a_max)."""


class RobotIdentity:
    """The part of a :class:`RobotHandle` every implementation holds alike.

    Subclasses set ``_id``, ``_model``, ``_mission`` and ``_navigator``.
    """

    _id: str
    _model: RobotModel
    _mission: Mission
    _navigator: Any

    @property
    def id(self) -> str:
        """Robot id."""
        return self._id

    @property
    def model(self) -> RobotModel:
        """The robot description."""
        return self._model

    @property
    def mission(self) -> Mission:
        """The validated mission."""
        return self._mission

    @property
    def navigator(self) -> Any:
        """This robot's PP (a ``cams.motion.navigation.Navigator``)."""
        return self._navigator

    def spend(self, joules: float) -> None:
        """A behaviour's own draw (a tool's), taken from the robot's battery if it has one."""
        battery = getattr(self, "battery", None)  # a robot node's (cams.runtime.battery)
        if battery is not None:
            battery.charge.draw(joules)

    def velocity(self, v: float, omega: float) -> None:
        """Command the body's speed (m/s) and turn rate (rad/s), as wheel rates for ``drive``."""
        self.drive(*wheel_speeds(v, omega, self._model))  # type: ignore[attr-defined]

    @property
    def site_map(self) -> MapView:
        """This robot's own map, read-only: what its PP plans on now."""
        prior = getattr(self, "prior", None)  # the map before any obstacle was learnt
        return MapView(self.navigator.site, self._model, self._mission.file.planner, prior)

    @property
    def teammates(self) -> dict[str, Teammate]:
        """Each teammate's latest claim and pose as heard (a robot node's; alone, none)."""
        estimates = getattr(self, "estimates", None)  # cams.runtime.estimates.TeamEstimator
        return estimates.teammates() if estimates is not None else {}

    def _taken(self, points: np.ndarray) -> np.ndarray:
        """Which of ``points`` a teammate's body covers (the node knows; alone, none)."""
        return np.zeros(len(points), dtype=bool)

    def standoff(
        self, point: Sequence[float], other_radius: float, other_separation: float = 0.0
    ) -> tuple[float, float]:
        """Where to work beside a robot of ``other_radius`` working at ``point``.

        The nearest free point, seen from this robot, on the circle round
        ``point`` that keeps both footprints and the larger ``separation``
        apart (and the traffic margin and a cell and a half more, so no planner's
        margin takes it);
        ``point`` itself if the whole circle is forbidden or covered.
        """
        site, g = self.navigator.site, self._model.geometry
        t = site.terrain
        sep = max(self._model.safety.separation, other_separation)
        reach = g.footprint_radius + other_radius + sep + MARGIN
        ring = ring_points(point, reach + 1.5 * t.resolution)
        x0, y0 = t.origin
        cols = np.round((ring[:, 0] - x0) / t.resolution).astype(int)
        rows = np.round((ring[:, 1] - y0) / t.resolution).astype(int)
        ok = (rows >= 0) & (rows < t.shape[0]) & (cols >= 0) & (cols < t.shape[1])
        ok[ok] = ~site.forbidden[rows[ok], cols[ok]]
        ok &= ~self._taken(ring)
        if not ok.any():
            return float(point[0]), float(point[1])
        here = np.asarray(self.pose[:2])
        best = ring[ok][np.argmin(np.hypot(*(ring[ok] - here).T))]
        return float(best[0]), float(best[1])


@runtime_checkable
class RobotHandle(Protocol):
    """Everything a behaviour may use of its robot; the robot node implements it.

    The robot node (``cams.robot``, issue 6) is the production implementation;
    tests may use an in-process one. Per control step the node sets ``time``
    and ``pose``, calls the active behaviour's ``step(dt)``, then advances the
    body by ``dt`` with the last ``drive`` command. While no behaviour is
    active the node drives (0, 0).
    """

    @property
    def id(self) -> str:
        """Robot id from the mission (``[[robots]] id``)."""

    @property
    def model(self) -> RobotModel:
        """The robot description (limits, geometry, ...)."""

    @property
    def mission(self) -> Mission:
        """The validated mission (tasks, robots, planner weights)."""

    @property
    def time(self) -> float:
        """Simulated seconds since mission start, at the start of this control step."""

    @property
    def pose(self) -> Pose:
        """Measured (noisy) pose (x, y, theta); behaviours never see the true pose."""

    @property
    def navigator(self) -> Navigation:
        """This robot's PP (a ``cams.motion.navigation.Navigator`` on its prior site maps)."""

    def drive(self, wheel_left: float, wheel_right: float) -> None:
        """Command wheel angular speeds (rad/s), held until the next call."""

    def velocity(self, v: float, omega: float) -> None:
        """Command speed (m/s) and turn rate (rad/s) instead, held until the next command."""

    @property
    def site_map(self) -> MapView:
        """This robot's own map, read-only (:class:`cams.team.views.MapView`)."""

    @property
    def teammates(self) -> dict[str, Teammate]:
        """Teammates' latest claims and poses as heard (:class:`cams.team.views.Teammate`)."""

    def task_progress(self, task_id: str) -> float:
        """Best-known progress 0..1 of any mission task: own work and teammates' broadcasts."""

    def roughness_at(self, x: float, y: float) -> float:
        """Terrain roughness (m) of the prior map at the nearest grid sample to (x, y)."""

    def emit(self, kind: str, **fields: Any) -> None:
        """Publish an event on ``robot/<id>/event``: a kind and msgpack-able fields."""

    def standoff(
        self, point: Sequence[float], other_radius: float, other_separation: float = 0.0
    ) -> tuple[float, float]:
        """Where to work beside another robot working at ``point`` (not on top of it)."""


class SensoryFeedback(Mapping[str, bool]):
    """Each behaviour set's sensory feedback, asked of its behaviour when ALLIANCE reads it.

    A set suppressed by the active one is not read (its motivation is 0 whatever
    its feedback), so ``applicable`` runs only for the sets that can matter.
    """

    def __init__(self, applicable: Callable[[str], bool], sets: Mapping[str, object]):
        self._applicable, self._sets, self._known = applicable, sets, {}  # sets: not copied

    def keys(self) -> KeysView[str]:
        """The sets' own key view: compared with another in C, not by the ABC's loop."""
        return self._sets.keys()

    def __getitem__(self, task_id: str) -> bool:
        known = self._known.get(task_id)
        if known is None:
            known = self._known[task_id] = self._applicable(task_id)
        return known

    def __iter__(self) -> Iterator[str]:
        return iter(self._sets)

    def __len__(self) -> int:
        return len(self._sets)


class Behavior(Legs):
    """Base class of every behaviour plug-in; override the lifecycle methods.

    It drives PP legs too (:class:`cams.team.legs.Legs`): ``go_to``, ``follow``, ``leg``.
    """

    #: The entry-point name missions use; set by subclasses for messages.
    name: ClassVar[str] = ""
    #: Task locations ("site", "goal") a task of this behaviour must give;
    #: mission validation reports the missing ones.
    requires: ClassVar[tuple[str, ...]] = ()
    #: Task locations it reads when given; any other location is refused.
    accepts: ClassVar[tuple[str, ...]] = ()
    #: Frozen dataclass of ``spec`` fields: this behaviour's task parameters.
    Params: ClassVar[type] = NoParams
    #: Capability name → frozen dataclass of its table: what the robot must have.
    capabilities: ClassVar[dict[str, type]] = {}
    #: Whether a robot with this behaviour runs in a process of its own under
    #: ``cams run --robots-per-process auto`` (a plug-in that may block or crash its host).
    own_process: ClassVar[bool] = False

    robot: RobotHandle
    #: The active task's typed parameters (set by ``start``).
    params: Any

    def setup(self, robot: RobotHandle) -> None:
        """Keep the robot handle; called once before any other method."""
        self.robot = robot

    def applicable(self, task: TaskSpec) -> bool:
        """Sensory feedback: the task is not done and every task it depends on is."""
        progress = self.robot.task_progress
        return progress(task.id) < 1.0 and all(progress(dep) >= 1.0 for dep in task.depends_on)

    def blocked(self, task: TaskSpec) -> str | None:
        """Why this robot cannot start ``task`` for a reason of its own; None if it can or waits.

        Asked while the robot is idle; a task blocked on every live robot that may
        do it for ``[mission] stranded_grace`` ends the mission naming each reason
        (:mod:`cams.runtime.blocked`). The default: the task is not done, its
        dependencies are, and ``applicable`` still says no. Override it to name the
        cause, or to return None while the task only waits for teammates' work.
        """
        progress = self.robot.task_progress
        if progress(task.id) >= 1.0 or any(progress(d) < 1.0 for d in task.depends_on):
            return None
        if self.applicable(task):
            return None
        return f"behaviour {self.name or type(self).__name__} is not applicable"

    def start(self, task: TaskSpec, progress: float) -> None:
        """Begin (or resume, at ``progress``) work on ``task``; no leg planned yet."""
        self.task = task
        self.params = task.params
        self.progress = progress
        self.leg = None

    def spend(self, joules: float) -> None:
        """Report energy the behaviour draws itself (a drill, a bucket): the battery pays it.

        On a handle without a battery (or none at all) it costs nothing.
        """
        spend = getattr(self.robot, "spend", None)
        if spend is not None:
            spend(joules)

    def capability(self, name: str) -> Any:
        """This robot's capability ``name``, typed by the dataclass in ``capabilities``."""
        return self.robot.mission.capabilities[self.robot.id][name]

    def check(self, task: TaskSpec, robots: Sequence[CapableRobot]) -> list[Problem]:
        """Validation's hook: what in ``task`` none of ``robots`` could ever do; none here.

        ``robots`` are the mission's robots that list this behaviour and have its
        capabilities (typed, :class:`cams.config.hooks.CapableRobot`). Each problem
        is a key path inside the task and a message (``("params.depth", "5 m is
        deeper than ...")``), reported with the file's other problems before
        anything starts. Called on a fresh instance, with no robot handle: it may
        read only ``task`` and ``robots``.
        """
        return []

    def step(self, dt: float) -> StepResult:
        """Advance by ``dt`` seconds of simulated time."""
        raise NotImplementedError(f"behaviour {self.name or type(self).__name__} has no step()")

    def estimate(self, task: TaskSpec, pose: Pose, model: RobotModel) -> float:
        """Seconds for a robot of ``model`` at ``pose`` to finish ``task``.

        The default for third-party behaviours: the straight line from ``pose``
        through the task's ``site``, ``goal`` and the points among its parameters
        (``kind=POINT``, in declaration order) at the model's top speed, plus the
        share of ``work`` seconds not yet done. Override it when the behaviour's
        time is made otherwise (the stock behaviours plan the path, see
        :mod:`cams.team.estimate`).
        """
        stops = [point for _, point in task_points(task)]
        here: tuple[float, ...] = pose
        travel = 0.0
        for stop in stops:
            travel += straight_time(model, here, stop)
            add(flat_energy(RollingEnergy.of(model), math.dist(here[:2], stop[:2])))
            here = tuple(stop)
        return travel + task.work * (1.0 - self.robot.task_progress(task.id))

    def energy(self, task: TaskSpec, pose: Pose, model: RobotModel) -> float:
        """Joules for a robot of ``model`` at ``pose`` to finish ``task``: a battery's check.

        The default: the terrain energy of every leg :meth:`estimate` plans (the
        planner's P(φ, k) along each path, :mod:`cams.team.tally`) and idle power
        over the estimate's seconds. Override it when the behaviour spends more
        (a tool's power, reported with :meth:`spend`; the stock excavate's
        ``power``) or drives a leg more than once for one estimate of it (the
        stock haul).
        """
        with tally() as legs:
            seconds = self.estimate(task, pose, model)
        return legs[0] + model.power.idle_power * max(seconds, 0.0)

    def stop(self, reason: str = "done") -> None:
        """Stop working on the task; the robot must be left standing.

        ``reason`` says why: ``done`` (SUCCESS), ``failed`` (FAILURE, or a fault of
        the behaviour's), ``preempted`` (ALLIANCE switched), ``canceled`` (the
        operator) or ``shutdown`` (the robot ends). A behaviour whose ``stop``
        takes no parameter is called without one.
        """
        self.robot.drive(0.0, 0.0)
