"""The key expressions of a mission on the bus (DESIGN §7): here and nowhere else."""

from __future__ import annotations

ROOT = "cams"
ROBOT_KINDS = ("state", "activity", "plan", "event", "obstacles", "admit")  # robot/<id>/<kind>


class Keys:
    """The key expressions of one mission, all under ``cams/<mission-id>/``.

    Each method with an id argument returns the concrete key for that id, or
    the wildcard expression for every id when called without one.
    """

    def __init__(self, mission_id: str):
        self.prefix = f"{ROOT}/{mission_id}"

    def all(self) -> str:
        """Every key of the mission (what the recorder subscribes to)."""
        return f"{self.prefix}/**"

    def state(self, robot: str = "*") -> str:
        """``robot/<id>/state``: pose, velocity, wheel speeds, energy; acknowledges a tick."""
        return f"{self.prefix}/robot/{robot}/state"

    def activity(self, robot: str = "*") -> str:
        """``robot/<id>/activity``: the ALLIANCE broadcast at rate rho."""
        return f"{self.prefix}/robot/{robot}/activity"

    def plan(self, robot: str = "*") -> str:
        """``robot/<id>/plan``: the trajectory table when it changes."""
        return f"{self.prefix}/robot/{robot}/plan"

    def event(self, robot: str = "*") -> str:
        """``robot/<id>/event``: obstacle_seen, stop_inserted, replanned, startup, takeover."""
        return f"{self.prefix}/robot/{robot}/event"

    def admit(self, robot: str = "*") -> str:
        """``robot/<id>/admit``: control takes the robot back, with its last known state."""
        return f"{self.prefix}/robot/{robot}/admit"

    def progress(self, robot: str = "*", task: str = "*") -> str:
        """``robot/<id>/progress/<task-id>``: progress 0..1 of a task, from its holder.

        Under the holder's own key space (schema 2) so that the access-control
        list can let each robot write only its own.
        """
        return f"{self.prefix}/robot/{robot}/progress/{task}"

    def obstacles(self, robot: str = "*") -> str:
        """``robot/<id>/obstacles``: obstacles a robot discovered."""
        return f"{self.prefix}/robot/{robot}/obstacles"

    def clock(self) -> str:
        """``clock``: simulated time ticks from mission control."""
        return f"{self.prefix}/clock"

    def control(self, cmd: str = "*") -> str:
        """``control/<cmd>``: start, pause, resume, abort, end, fault, contact, beat, release."""
        return f"{self.prefix}/control/{cmd}"

    def view(self) -> str:
        """``view``: what mission control knows, a few times a wall second, for watchers."""
        return f"{self.prefix}/view"

    def alive(self, ident: str = "*") -> str:
        """``alive/<id>``: liveliness tokens of robots and mission control."""
        return f"{self.prefix}/alive/{ident}"

    def kind_of(self, key: str) -> tuple[str, str | None]:
        """The message kind a key carries and the id in it, e.g. ("state", "scout1").

        Raises:
            ValueError: the key is not one of this mission's key expressions.
        """
        rest = key[len(self.prefix) + 1 :].split("/") if key.startswith(self.prefix + "/") else []
        match rest:
            case ["robot", ident, kind] if kind in ROBOT_KINDS:
                return kind, ident
            case ["robot", ident, "progress", _task]:
                return "progress", ident
            case ["clock"]:
                return "clock", None
            case ["view"]:
                return "view", None
            case ["control", cmd]:
                return "control", cmd
            case ["alive", ident]:
                return "alive", ident
        raise ValueError(f"not a CAMS key of mission {self.prefix!r}: {key!r}")
