"""Deploy a beacon: stand still for the task's ``work`` seconds (a third-party plug-in)."""

from cams.behavior import Behavior, Status, StepResult


class DeployBeacon(Behavior):
    """Stand and deploy for ``work`` seconds; progress is the share of that time."""

    name = "deploy_beacon"

    def step(self, dt):
        """Hold still and count deployment time."""
        self.robot.drive(0.0, 0.0)
        work = self.task.work
        self.progress = 1.0 if work <= 0 else self.progress + dt / work
        if self.progress >= 1.0 - 1e-9:  # a whole number of steps sums with rounding
            self.progress = 1.0
        return StepResult(Status.SUCCESS if self.progress >= 1.0 else Status.RUNNING, self.progress)
