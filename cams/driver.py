"""The driver API, at the import path third-party drivers use.

``from cams.driver import Driver, DriverRobot, Odometry, Stamped`` is the stable
way in, with ``spec`` to declare typed parameters; the code lives in
:mod:`cams.drivers.driver`. Register a driver class in the entry-point group
``cams.drivers``. See docs/drivers.md.
"""

from cams.config.registry import DRIVER_GROUP, UnknownDriver, load_driver
from cams.config.schema import spec
from cams.drivers.driver import Driver, DriverRobot, Odometry, Stamped

__all__ = [
    "DRIVER_GROUP",
    "Driver",
    "DriverRobot",
    "Odometry",
    "Stamped",
    "UnknownDriver",
    "load_driver",
    "spec",
]
