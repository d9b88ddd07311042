"""A battery's state of charge: drained by the energy the body draws, refilled at a charger.

The charge is a fraction of ``[battery] capacity`` (kJ). Every joule the body
draws (the ``[power]`` model: rolling on the terrain's slope and roughness, idle
power, and what a behaviour reports it spends) takes ``1 / capacity`` of it; a
charger puts ``charge_power`` (kW) in while the robot stands at its slot, so on
a charger the charge rises at ``(charge_power - idle_power) / capacity`` per
second. At 0 the battery is flat (``depleted``) and stays so.
"""

from __future__ import annotations

from cams.config.robot_model import Battery

KILO = 1000.0


class Charge:
    """State of charge of one battery, with the summary's counters.

    Args:
        battery: the robot description's ``[battery]``.
        level: the state of charge at the start (0..1).
    """

    def __init__(self, battery: Battery, level: float = 1.0):
        self.battery = battery
        self.capacity = battery.capacity * KILO  # J
        self.level = min(max(float(level), 0.0), 1.0)
        self.lowest = self.level
        self.charges = 0  # times it began charging
        self.charging_time = 0.0  # s on a charger
        self.depleted = self.level <= 0.0

    @property
    def joules(self) -> float:
        """Energy stored now (J)."""
        return self.level * self.capacity

    @property
    def spare(self) -> float:
        """Energy stored above the reserve (J): what a plan may use; negative below it."""
        return (self.level - self.battery.reserve) * self.capacity

    def draw(self, joules: float) -> None:
        """The body drew ``joules`` (J; a negative amount is ignored)."""
        if joules > 0.0 and not self.depleted:
            self.set(self.level - joules / self.capacity)

    def put(self, dt: float) -> None:
        """``dt`` seconds on a charger: ``charge_power`` in, up to full."""
        if self.depleted:
            return
        self.charging_time += dt
        self.set(self.level + self.battery.charge_power * KILO * dt / self.capacity)

    def set(self, level: float) -> None:
        """The state of charge is ``level`` (clipped to 0..1), as measured or computed."""
        self.level = min(max(float(level), 0.0), 1.0)
        self.lowest = min(self.lowest, self.level)
        if self.level <= 0.0:
            self.depleted = True
