"""The driver API: the small seam between a robot node and the body it moves.

A driver's lifecycle is short: the node builds it from its typed ``Params``
(``[robots.driver]`` in the mission), calls :meth:`Driver.setup` once with the
robot it serves, then, at every control step, reads :meth:`Driver.pose` and
sends :meth:`Driver.wheels` (or :meth:`Driver.command`); :meth:`Driver.stop`
brings the body to rest at once and :meth:`Driver.close` lets it go, with a
zero velocity first.

A *steppable* driver (``sim``) moves its body only when told to
(:meth:`Driver.advance`), so mission control's lockstep can drive it in
simulated time. A real body moves on its own time: its driver needs the
field clock (``[mission] clock = "wall"``), and mission validation says so.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, ClassVar

from cams.config.params import NoParams
from cams.config.robot_model import RobotModel
from cams.world.kinematics import Pose, body_velocity


@dataclass(frozen=True, slots=True)
class Stamped:
    """A measured pose in the mission frame and when it was measured."""

    pose: Pose
    stamp: float  # the driver's clock: simulated s (steppable), wall s since the epoch (real)


@dataclass(frozen=True, slots=True)
class Odometry:
    """The body's motion as its driver last knew it."""

    v: float  # m/s, forward
    omega: float  # rad/s, counter-clockwise
    distance: float  # m rolled since the mission started
    energy: float  # J drawn since the mission started


@dataclass(frozen=True)
class DriverRobot:
    """What a driver is told of the robot it serves (:meth:`Driver.setup`)."""

    id: str
    model: RobotModel
    start: Pose  # the mission pose the body starts at: ties a robot's odom frame to the mission's
    seed: int  # of the body's noise, for a simulated one
    roughness: Callable[[float, float], float]  # the true terrain's roughness at (x, y), m
    session: Any  # the robot node's zenoh session (the CAMS bus)
    wake: Callable[[], None]  # wakes the node at once: call it (only) from a fresh reading
    slope: Callable[[float, float, float], float] | None = None  # rise/run at (x, y) along θ


class Driver:
    """A robot's body as its node reaches it; subclass it and register it under ``cams.drivers``.

    Attributes:
        Params: the frozen dataclass of the driver's parameters (``[robots.driver]``).
        steppable: whether the body moves only when :meth:`advance` says (a simulator).
        own_process: whether its robot runs in a process of its own under
            ``cams run --robots-per-process auto`` (a driver that may block its host).
    """

    Params: ClassVar[type] = NoParams
    steppable: ClassVar[bool] = False
    own_process: ClassVar[bool] = False

    def __init__(self, params: Any = None):
        self.params = self.Params() if params is None else params
        self.robot: DriverRobot | None = None

    def setup(self, robot: DriverRobot) -> None:
        """Take up the body of ``robot``: open connections, declare topics."""
        self.robot = robot

    def wheels(self, left: float, right: float) -> None:
        """Drive the wheels at these rates (rad/s) until told otherwise.

        The default sends the body velocity eq. (2) gives with the model's
        wheel radius and track width through :meth:`command`.
        """
        assert self.robot is not None
        g = self.robot.model.geometry
        self.command(*body_velocity(left, right, g.wheel_radius, g.track_width))

    def command(self, v: float, omega: float) -> None:
        """Drive at this body velocity (m/s, rad/s) until told otherwise."""
        raise NotImplementedError

    def pose(self) -> Stamped:
        """The pose as the robot's localisation reports it now, in the mission frame."""
        raise NotImplementedError

    def where(self) -> Pose:
        """Where the body is, as best known: a simulator's truth, a real robot's odometry."""
        return self.pose().pose

    def odometry(self) -> Odometry:
        """The body's speed and its totals: distance rolled and energy drawn."""
        raise NotImplementedError

    def battery(self) -> float | None:
        """State of charge in [0, 1]; None when the body does not report one."""
        return None

    def fresh(self) -> bool:
        """Whether a reading came since the last :meth:`pose`: a real body's cue for a step.

        A steppable body has none: it moves only when advanced.
        """
        return False

    def answers(self) -> list[float]:
        """Wall seconds from each reading to the command that answered it, since the last call.

        A real body's loop delay (``loop_timing`` events); a steppable body has none.
        """
        return []

    def trouble(self) -> str | None:
        """Why the body cannot be driven now (stale odometry, say), or None when it can."""
        return None

    def lost(self) -> str | None:
        """Why the body is gone for good (its node then leaves the team), or None."""
        return None

    def stop(self) -> None:
        """Come to rest now: a zero velocity."""
        self.command(0.0, 0.0)

    def close(self) -> None:
        """Let the body go, at rest: sends a zero velocity first."""
        self.stop()

    # -- steppable drivers only ---------------------------------------------------------
    def advance(self, dt: float) -> None:
        """Move the body ``dt`` simulated seconds under the last command (steppable only)."""
        raise TypeError(f"{type(self).__name__} is not steppable: its body keeps its own time")

    def hold(self, dt: float) -> None:
        """Stand braked for ``dt`` seconds: no control steps; a real body is told zero."""
        self.stop()

    def resume(self, pose: Pose, distance: float, energy: float, t: float) -> None:
        """A restarted node takes up the body where control last knew it.

        A real body is where it is, and says so itself: the default does nothing.
        """
