"""The simulated differential-drive body: kinematics (1) driven by wheel rates, with model errors.

The controller believes the robot file's r_w and d_w; the body moves with its
own, off by the ``[body]`` errors, adds Gaussian wheel-rate noise, loses a
fraction of its motion to slip on rough ground, and reports a noisy pose. All
randomness comes from one seeded generator, so a run is repeatable. Its normal
draws are taken a block at a time (:class:`Normals`): one call into numpy per
1024 draws, not one per control sub-step.
"""

from __future__ import annotations

import math

import numpy as np

from cams.config.robot_model import RobotModel
from cams.world.energy import RollingEnergy
from cams.world.kinematics import Pose, body_velocity


class Normals:
    """Standard normal draws of one generator, drawn ``block`` at a time."""

    def __init__(self, rng: np.random.Generator, block: int = 1024):
        self.rng, self.block = rng, block
        self._drawn: list[float] = []
        self._next = 0

    def take(self, k: int) -> list[float]:
        """The next ``k`` draws."""
        if self._next + k > len(self._drawn):
            self._drawn = self._drawn[self._next :] + self.rng.standard_normal(self.block).tolist()
            self._next = 0
        self._next += k
        return self._drawn[self._next - k : self._next]


class Body:
    """One robot's true motion, seeded.

    Args:
        model: the robot; its ``[body]`` table gives the default errors and noise.
        pose: true initial (x, y, θ).
        seed: seed of the noise generator.
        wheel_radius_error: fraction; one number for both wheels or (left, right).
        track_width_error, wheel_speed_noise, pose_noise, slip: override ``model.body``.
    """

    def __init__(
        self,
        model: RobotModel,
        pose: Pose,
        seed: int = 0,
        *,
        wheel_radius_error: float | tuple[float, float] | None = None,
        track_width_error: float | None = None,
        wheel_speed_noise: float | None = None,
        pose_noise: float | None = None,
        slip: float | None = None,
    ):
        """Set the true geometry and noise levels."""
        b, g = model.body, model.geometry
        err = b.wheel_radius_error if wheel_radius_error is None else wheel_radius_error
        left, right = (err, err) if isinstance(err, int | float) else err
        self.model = model
        self.wheel_radius = (g.wheel_radius * (1.0 + left), g.wheel_radius * (1.0 + right))
        tw = b.track_width_error if track_width_error is None else track_width_error
        self.track_width = g.track_width * (1.0 + tw)
        noise = b.wheel_speed_noise if wheel_speed_noise is None else wheel_speed_noise
        self.wheel_speed_noise = noise
        self.pose_noise = b.pose_noise if pose_noise is None else pose_noise
        self.slip = b.slip if slip is None else slip
        self.energy_model = RollingEnergy.of(model)
        self.normals = Normals(np.random.default_rng(seed))
        self.x, self.y, self.theta = (float(c) for c in pose)
        self.v = self.omega = 0.0
        self.time = self.odometer = self.energy = 0.0

    @property
    def pose(self) -> Pose:
        """True (x, y, θ); θ is not wrapped."""
        return self.x, self.y, self.theta

    def measured_pose(self) -> Pose:
        """The pose a localisation system reports: true pose plus Gaussian noise.

        Position noise has std ``pose_noise`` m; heading noise pose_noise / d_w rad.
        """
        if self.pose_noise == 0.0:
            return self.pose
        nx, ny, nt = (self.pose_noise * n for n in self.normals.take(3))
        return self.x + nx, self.y + ny, self.theta + nt / self.model.geometry.track_width

    def hold(self, dt: float) -> Pose:
        """Stand still for dt seconds, wheels commanded to zero (braked): no noise, no slip.

        A parked robot with nothing to do costs its node no control sub-steps; it
        draws only idle power.
        """
        self.v = self.omega = 0.0
        self.time += dt
        self.energy += self.model.power.idle_power * dt
        return self.pose

    def step(
        self,
        wheel_left: float,
        wheel_right: float,
        dt: float,
        roughness: float = 0.0,
        slope: float = 0.0,
    ) -> Pose:
        """Drive the wheels at these rates (rad/s) for dt seconds; return the true pose.

        ``roughness`` is the terrain φ under the robot (m): a fraction
        slip × φ / max_roughness of the motion is lost. ``slope`` (rise over run
        along the heading) only affects energy, which is the planner's own model
        (:class:`cams.world.energy.RollingEnergy`) over the distance rolled plus idle power.
        The unicycle (1) is integrated exactly for constant (v, ω) over the step.
        """
        if self.wheel_speed_noise > 0.0:
            nl, nr = self.normals.take(2)
            wheel_left += self.wheel_speed_noise * nl
            wheel_right += self.wheel_speed_noise * nr
        rl, rr = self.wheel_radius
        # (2) with unequal radii: scale the left rate so both wheels share radius rr
        v, omega = body_velocity(wheel_left * rl / rr, wheel_right, rr, self.track_width)
        keep = 1.0 - min(1.0, self.slip * roughness / self.model.limits.max_roughness)
        v, omega = v * keep, omega * keep
        dth = omega * dt
        if abs(dth) < 1e-9:
            self.x += v * dt * math.cos(self.theta + 0.5 * dth)
            self.y += v * dt * math.sin(self.theta + 0.5 * dth)
        else:
            r = v / omega
            self.x += r * (math.sin(self.theta + dth) - math.sin(self.theta))
            self.y -= r * (math.cos(self.theta + dth) - math.cos(self.theta))
        self.theta += dth
        self.v, self.omega = v, omega
        self.time += dt
        self.odometer += abs(v) * dt
        along = slope if v >= 0.0 else -slope
        rolled = self.energy_model(
            np.float64(roughness), np.float64(along), np.float64(abs(v) * dt)
        )
        self.energy += float(rolled) + self.model.power.idle_power * dt
        return self.pose
