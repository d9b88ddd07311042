"""A robot's estimates of task times for L-ALLIANCE: its behaviours, teammates' poses.

The engine (:class:`cams.team.alliance.Alliance`) asks how long a claim should
take. This robot answers with its own behaviour of that task, for the
claimant's model and the claimant's pose when the claim began, taken from the
teammate's activity broadcast that made the claim (an activity carries the
sender's pose at its decision instant, the claim's start). It does not take the
claimant's word for the time. Activities reach every robot at fixed ticks in a
fixed order (:mod:`cams.runtime.inbox`), so the estimate is repeatable, and no
robot needs to follow every teammate's state.
"""

from __future__ import annotations

import math
from collections import deque
from typing import Any

from cams.net.messages import Activity
from cams.team.behavior import Pose
from cams.team.views import Teammate

POSES_KEPT = 64  # poses kept per teammate: claims are estimated within a few ticks


class TeamEstimator:
    """The :class:`cams.team.alliance.Estimator` of one robot node.

    Args:
        node: the robot node: its mission, id, pose now (for its own claims), and
            its behaviour and task spec per behaviour set (filled in after this).
    """

    def __init__(self, node: Any):  # a RobotNode (which imports this module)
        self.node = node
        self.mission = node.mission
        self.robot_id = node.id
        self.poses: dict[str, deque[tuple[float, Pose]]] = {}
        self.latest: dict[str, Teammate] = {}  # each teammate's newest activity, as heard
        self._kinds: dict[tuple[str, str], str] = {}

    def prepare(self) -> None:
        """Estimate every claim the team can make from where it starts, before the first tick.

        Estimates are planned tours, kept by cell (:mod:`cams.team.estimate`), and
        the first ALLIANCE update asks for a whole team's at once: made before the
        node joins, they cost no tick (on the field clock such a tick was tens of
        milliseconds late).
        """
        for robot in self.mission.robots:
            for task in self.node.tasks.values():
                if task.behavior in robot.behaviors:
                    self.estimate(robot.id, task.id, 0.0)

    def saw(self, activity: Activity) -> None:
        """Keep a teammate's pose at its activity's time, and its claim (the behaviours' view)."""
        last = self.latest.get(activity.robot)
        if last is None or activity.t >= last.t:
            pose = activity.pose
            self.latest[activity.robot] = Teammate(
                activity.robot,
                activity.t,
                None if pose is None else (float(pose[0]), float(pose[1]), float(pose[2])),
                activity.task,
                float(activity.progress),
            )
        if activity.pose is None:
            return
        x, y, theta = activity.pose
        pose: Pose = (float(x), float(y), float(theta))
        seen = self.poses.get(activity.robot)
        if seen is None:
            seen = self.poses[activity.robot] = deque(maxlen=POSES_KEPT)
        seen.append((activity.t, pose))

    def teammates(self) -> dict[str, Teammate]:
        """Each teammate's newest claim and pose (a copy: the behaviours' read-only view)."""
        return dict(self.latest)

    def pose_at(self, robot: str, t: float) -> Pose:
        """``robot``'s pose at ``t``: its latest activity's at or before ``t``, else its start."""
        if robot == self.robot_id:
            return self.node.pose
        best: Pose = tuple(self.mission.robot(robot).start)  # type: ignore[assignment]
        for when, pose in self.poses.get(robot, ()):
            if when <= t + 1e-6:
                best = pose
        return best

    def estimate(self, robot: str, task: str, since: float) -> float | None:
        """Seconds ``robot`` should need for ``task`` from where it stood at ``since``."""
        behavior = self.node.behaviors.get(task)
        if behavior is None:
            return None
        seconds = behavior.estimate(
            self.node.tasks[task], self.pose_at(robot, since), self.mission.model_of(robot)
        )
        return float(seconds) if math.isfinite(seconds) and seconds >= 0 else None

    def kind(self, robot: str, task: str) -> str:
        """``<model>/<behaviour>``: what learning files the sample under (asked every tick)."""
        kind = self._kinds.get((robot, task))
        if kind is None:
            kind = f"{self.mission.robot(robot).model}/{self.node.tasks[task].behavior}"
            self._kinds[robot, task] = kind
        return kind
