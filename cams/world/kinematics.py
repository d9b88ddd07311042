"""Differential-drive kinematics (DESIGN §2): unicycle pose, wheel rates ⇄ (v, ω)."""

from __future__ import annotations

from cams.config.robot_model import RobotModel

Pose = tuple[float, float, float]
"""x, y (m, world frame), θ (rad from +x)."""


def wheel_speeds(v: float, omega: float, model: RobotModel) -> tuple[float, float]:
    """Wheel rates (ω_L, ω_R) in rad/s from (v, ω), eq. (8)."""
    r, d = model.geometry.wheel_radius, model.geometry.track_width
    return (2.0 * v - d * omega) / (2.0 * r), (2.0 * v + d * omega) / (2.0 * r)


def body_velocity(
    wheel_left: float, wheel_right: float, wheel_radius: float, track_width: float
) -> tuple[float, float]:
    """(v, ω) of a differential drive from its wheel rates, eq. (2)."""
    return (
        wheel_radius * (wheel_right + wheel_left) / 2.0,
        wheel_radius * (wheel_right - wheel_left) / track_width,
    )
