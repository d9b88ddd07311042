"""The goal checker of PP: within tolerance, or close the gap from the measured pose.

When the reference comes to rest, v_r = ω_r = 0 and the tracking law's gain ξ
is 0, so the robot stops wherever the initial error left it. The
:class:`Navigator <cams.motion.navigation.Navigator>` then checks the measured
pose against the robot file's ``[tracking] goal_tolerance``; outside it, it waits
for the robot to stand, and drives a short corrective trajectory planned from the
measured pose (a turn in place onto the goal, a line, the final turn to the goal
heading), at most :data:`ATTEMPTS` times. The outcome is an :class:`Arrival`:
``arrived`` or ``missed``, with the residual.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from cams.config.robot_model import GoalTolerance
from cams.motion.segments import wrap_angle
from cams.world.kinematics import Pose

ATTEMPTS = 3  # corrective trajectories before PP reports `missed`
SETTLE = 2.0  # s after the reference's rest to let the law bring the robot to a stand


@dataclass(frozen=True)
class Arrival:
    """How a goal ended: ``arrived`` within tolerance, or ``missed`` and why.

    Attributes:
        status: ``arrived`` or ``missed``.
        t: when it was decided (mission seconds).
        distance: metres from the measured pose to the goal.
        heading: goal heading minus measured heading in (−π, π]; None if the goal has none.
        attempts: corrective trajectories driven.
        reason: why it missed, else None.
    """

    status: str
    t: float
    distance: float
    heading: float | None
    attempts: int
    reason: str | None = None

    def event(self) -> tuple[str, dict]:
        """The event that reports it: kind ``arrived`` or ``missed``, and its fields."""
        fields = {"distance": self.distance, "heading": self.heading, "attempts": self.attempts}
        if self.reason is not None:
            fields["reason"] = self.reason
        return self.status, fields

    def describe(self) -> str:
        """One line: status, residual in cm and degrees, attempts, reason."""
        yaw = "" if self.heading is None else f", {math.degrees(self.heading):.2f} deg"
        text = f"{self.status}: residual {self.distance * 100:.2f} cm{yaw}"
        text += f" after {self.attempts} corrective attempt{'s' * (self.attempts != 1)}"
        return text + (f" ({self.reason})" if self.reason else "")


def residual(goal: tuple[float, ...], pose: Pose) -> tuple[float, float | None]:
    """(distance, heading error) of ``pose`` from ``goal``; heading None for an (x, y) goal."""
    heading = wrap_angle(float(goal[2]) - float(pose[2])) if len(goal) == 3 else None
    return float(math.dist(goal[:2], pose[:2])), heading


def within(tolerance: GoalTolerance, goal: tuple[float, ...], pose: Pose) -> bool:
    """Whether ``pose`` is within the goal tolerance (heading only if the goal has one)."""
    distance, heading = residual(goal, pose)
    yaw_ok = heading is None or abs(heading) <= math.radians(tolerance.yaw_deg)
    return distance <= tolerance.xy and yaw_ok
