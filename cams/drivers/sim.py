"""``sim``: the simulated body (:class:`cams.world.sim.Body`) behind the driver API.

It is the default driver and the only steppable one: the body moves when the
node advances it, by mission control's clock, so a seeded mission repeats.
"""

from __future__ import annotations

from cams.drivers.driver import Driver, DriverRobot, Odometry, Stamped
from cams.world.kinematics import Pose, wheel_speeds
from cams.world.sim import Body


class SimDriver(Driver):
    """The simulated differential drive: wheel rates in, a noisy pose out."""

    steppable = True

    def setup(self, robot: DriverRobot) -> None:
        """Build the seeded body at the robot's start pose."""
        super().setup(robot)
        self.body = Body(robot.model, robot.start, seed=robot.seed)
        self._roughness = robot.roughness
        self._slope = robot.slope
        self._wheels = (0.0, 0.0)

    def wheels(self, left: float, right: float) -> None:
        """Wheel rates held until the next call."""
        self._wheels = (left, right)

    def command(self, v: float, omega: float) -> None:
        """A body velocity, turned into wheel rates with the model's geometry, eq. (8)."""
        assert self.robot is not None
        self._wheels = wheel_speeds(v, omega, self.robot.model)

    def pose(self) -> Stamped:
        """The true pose plus the body's localisation noise."""
        return Stamped(self.body.measured_pose(), self.body.time)

    def where(self) -> Pose:
        """The true pose."""
        return self.body.pose

    def odometry(self) -> Odometry:
        """The body's true speed, distance and energy."""
        b = self.body
        return Odometry(b.v, b.omega, b.odometer, b.energy)

    def advance(self, dt: float) -> None:
        """Drive the body ``dt`` s on the roughness and slope under it."""
        x, y, theta = self.body.pose
        slope = self._slope(x, y, theta) if self._slope is not None else 0.0
        self.body.step(*self._wheels, dt, roughness=self._roughness(x, y), slope=slope)

    def hold(self, dt: float) -> None:
        """Braked: no noise, no slip, idle power only."""
        self._wheels = (0.0, 0.0)
        self.body.hold(dt)

    def resume(self, pose: Pose, distance: float, energy: float, t: float) -> None:
        """Put the fresh body where control last knew it, at rest."""
        b = self.body
        b.x, b.y, b.theta = (float(v) for v in pose)
        b.odometer, b.energy, b.time = distance, energy, t
