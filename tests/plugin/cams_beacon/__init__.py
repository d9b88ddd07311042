"""Deploy a beacon: stand still for the task's ``work`` seconds (a third-party plug-in).

It brings its own configuration: task parameters (``channel``, ``power``,
``label``) and the ``radio`` capability its robot must have.
"""

from dataclasses import dataclass

from cams.behavior import Behavior, Status, StepResult, spec


@dataclass(frozen=True, kw_only=True)
class BeaconParams:
    """A deploy_beacon task's parameters."""

    channel: int = spec(min=1, max=16, doc="radio channel the beacon transmits on")
    power: float = spec(0.5, min=0.0, max=1.0, doc="share of full transmit power")
    label: str = spec("beacon", pattern=r"[a-z0-9-]+", doc="name it broadcasts")


@dataclass(frozen=True, kw_only=True)
class Radio:
    """The ``radio`` capability: the robot carries a beacon transmitter."""

    range: float = spec(min=0.0, min_exclusive=True, doc="m at full power")


class DeployBeacon(Behavior):
    """Stand and deploy for ``work`` seconds; progress is the share of that time."""

    name = "deploy_beacon"
    Params = BeaconParams
    capabilities = {"radio": Radio}

    def step(self, dt):
        """Hold still and count deployment time; say what was deployed when done."""
        self.robot.drive(0.0, 0.0)
        work = self.task.work
        self.progress = 1.0 if work <= 0 else self.progress + dt / work
        if self.progress >= 1.0 - 1e-9:  # a whole number of steps sums with rounding
            self.progress = 1.0
            radio = self.capability("radio")
            self.robot.emit(
                "beacon_deployed",
                channel=self.params.channel,
                power=self.params.power,
                label=self.params.label,
                range=radio.range * self.params.power,
                params=type(self.params).__name__,
                radio=type(radio).__name__,
            )
        return StepResult(Status.SUCCESS if self.progress >= 1.0 else Status.RUNNING, self.progress)
