"""Trajectory tracking (DESIGN §5, paper §III-C): error posture, tracking law, saturation, wheels.

The law is the one whose closed-loop stability is proven (Samson; de Luca,
Oriolo & Vendittelli), which the paper's ξ uses::

    v = v_r cos θ_e + ξ x_e
    ω = ω_r + c₂ v_r sinc(θ_e) y_e + ξ θ_e,    ξ = 2 c₁ √(ω_r² + c₂ v_r²)

Every command then passes through :func:`saturate`, the one place that enforces
all four limits (3), and :func:`cams.world.kinematics.wheel_speeds` turns it into wheel rates (8).
Everything here is scalar ``math`` on floats: one control step costs a few µs.
"""

from __future__ import annotations

import math

from cams.config.robot_model import Limits, RobotModel
from cams.world.kinematics import Pose


def error_posture(ref: Pose, cur: Pose) -> Pose:
    """(x_e, y_e, θ_e) of eq. (5): the reference seen from the robot's frame, θ_e in (−π, π]."""
    dx, dy = ref[0] - cur[0], ref[1] - cur[1]
    c, s = math.cos(cur[2]), math.sin(cur[2])
    return c * dx + s * dy, -s * dx + c * dy, math.pi - (math.pi - (ref[2] - cur[2])) % math.tau


def sinc(x: float) -> float:
    """sin(x)/x, equal to 1 at 0 (series below 1e-4, where the quotient loses digits)."""
    return 1.0 - x * x / 6.0 if abs(x) < 1e-4 else math.sin(x) / x


def saturate(
    v: float, omega: float, prev_v: float, prev_omega: float, dt: float, limits: Limits
) -> tuple[float, float]:
    """The one saturation of (3): |v| ≤ v_max, |ω| ≤ ω_max, |v̇| ≤ a_max, |ω̇| ≤ γ_max.

    Both steps keep the direction of the command in the (v, ω) plane instead of
    clipping each axis: the magnitudes are scaled by one factor, which keeps the
    curvature ω/v the law asks for (clipping ω alone at full v turns wider than
    asked and makes high gains limit-cycle under large errors); then the step from
    the previous command is shortened until both rate limits hold. The previous
    command obeyed the magnitude limits, so every point of that step does too.
    """
    scale = max(1.0, abs(v) / limits.v_max, abs(omega) / limits.omega_max)
    dv, dw = v / scale - prev_v, omega / scale - prev_omega
    step = 1.0
    if abs(dv) > limits.a_max * dt:
        step = limits.a_max * dt / abs(dv)
    if abs(dw) > limits.gamma_max * dt:
        step = min(step, limits.gamma_max * dt / abs(dw))
    if step == 1.0:
        return v / scale, omega / scale
    return prev_v + step * dv, prev_omega + step * dw


class TrackingController:
    """The tracking law with the robot file's gains c₁, c₂, and the saturation state.

    It remembers the last command, which the rate limits need; call :meth:`reset`
    when the body is known to stand still (e.g. a new trajectory from rest).
    """

    def __init__(self, model: RobotModel):
        """Take gains and limits from ``model``; start at rest."""
        self.model = model
        self.c1 = model.tracking.c1
        self.c2 = model.tracking.c2
        self.limits = model.limits
        self.v = 0.0
        self.omega = 0.0
        self.error: Pose = (0.0, 0.0, 0.0)

    def reset(self, v: float = 0.0, omega: float = 0.0) -> None:
        """Set the previous command the rate limits start from."""
        self.v, self.omega = v, omega

    def law(self, ref: tuple[float, float, float, float, float], pose: Pose) -> tuple[float, float]:
        """Unsaturated (v, ω) of the tracking law for reference (x, y, θ, v_r, ω_r)."""
        xe, ye, te = self.error = error_posture(ref[:3], pose)
        vr, wr = ref[3], ref[4]
        xi = 2.0 * self.c1 * math.sqrt(wr * wr + self.c2 * vr * vr)
        return (vr * math.cos(te) + xi * xe, wr + self.c2 * vr * sinc(te) * ye + xi * te)

    def command(
        self, ref: tuple[float, float, float, float, float], pose: Pose, dt: float
    ) -> tuple[float, float]:
        """Saturated (v, ω) for this control step; ``pose`` is the measured pose."""
        v, omega = self.law(ref, pose)
        self.v, self.omega = saturate(v, omega, self.v, self.omega, dt, self.limits)
        return self.v, self.omega
