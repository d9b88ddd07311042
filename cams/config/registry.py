"""The plug-in registries: entry-point groups and what is installed in each.

Two groups: ``cams.behaviors`` (what a robot does) and ``cams.drivers`` (how a
node reaches its body). Mission validation asks them what exists and what it
needs, and ``cams behaviors`` which package brought each. The registry sits
below the base classes (:mod:`cams.team.behavior`, :mod:`cams.drivers.driver`),
so it knows a plug-in by its methods rather than by its base class.
"""

from __future__ import annotations

from dataclasses import dataclass
from importlib import metadata
from typing import Any

ENTRY_POINT_GROUP = "cams.behaviors"
#: The lifecycle a behaviour class must have (``cams.behavior.Behavior`` gives it).
LIFECYCLE = ("setup", "applicable", "start", "step", "stop")
DRIVER_GROUP = "cams.drivers"
#: What a driver class must have (``cams.drivers.driver.Driver`` gives it).
DRIVER_API = ("setup", "wheels", "command", "pose", "odometry", "stop", "close")


class UnknownPlugin(LookupError):
    """A plug-in name that no installed package registers in its group."""

    def __init__(self, what: str, name: str, installed: list[str]):
        self.name = name
        self.installed = installed
        listing = ", ".join(installed) if installed else "none"
        super().__init__(f"unknown {what} {name!r} (installed: {listing})")


class UnknownBehavior(UnknownPlugin):
    """A behaviour name that no installed package registers."""

    def __init__(self, name: str, installed: list[str]):
        super().__init__("behaviour", name, installed)
        self.behavior = name


class UnknownDriver(UnknownPlugin):
    """A driver name that no installed package registers."""

    def __init__(self, name: str, installed: list[str]):
        super().__init__("driver", name, installed)


@dataclass(frozen=True)
class Installed:
    """One registered plug-in: where it comes from, and its class or why it does not load."""

    name: str
    target: str  # the entry point's "module:Class"
    package: str  # the distribution that registers it
    version: str
    cls: type[Any] | None
    error: str | None  # one line, when the class cannot be loaded


class Group:
    """One entry-point group: its plug-ins by name, loaded once and checked for their methods."""

    def __init__(
        self, group: str, unknown: type[UnknownPlugin], base: str, methods: tuple[str, ...]
    ):
        self.group, self.unknown, self.base, self.methods = group, unknown, base, methods
        self._loaded: dict[str, type[Any]] = {}  # a class once loaded: its module stays imported

    def installed(self) -> dict[str, metadata.EntryPoint]:
        """Entry-point name → entry point, for every registered plug-in."""
        return {ep.name: ep for ep in metadata.entry_points(group=self.group)}

    def load(self, name: str) -> type[Any]:
        """Import and return the class registered as ``name``.

        A class once loaded is kept: reading every installed package's entry
        points costs milliseconds, and a host's robots ask for each of theirs.
        """
        if (cls := self._loaded.get(name)) is not None:
            return cls
        installed = self.installed()
        if name not in installed:
            raise self.unknown(name, sorted(installed))  # type: ignore[call-arg]
        cls = installed[name].load()
        if not (
            isinstance(cls, type) and all(callable(getattr(cls, m, None)) for m in self.methods)
        ):
            raise TypeError(f"entry point {name!r} does not name a {self.base} subclass")
        self._loaded[name] = cls
        return cls

    def discover(self) -> list[Installed]:
        """Every registered plug-in, by name; one that fails to import says why."""
        found = []
        for name, ep in sorted(self.installed().items()):
            dist = ep.dist
            cls, error = None, None
            try:
                cls = self.load(name)
            except Exception as exc:  # a broken plug-in is listed with its error, not a crash
                error = f"{type(exc).__name__}: {exc}"
            found.append(
                Installed(
                    name=name,
                    target=ep.value,
                    package=dist.name if dist else "?",
                    version=dist.version if dist else "?",
                    cls=cls,
                    error=error,
                )
            )
        return found

    def classes(self) -> dict[str, type[Any] | str]:
        """Plug-in name → its class, or the one-line reason it cannot be loaded."""
        return {p.name: p.cls if p.cls is not None else str(p.error) for p in self.discover()}


BEHAVIORS = Group(ENTRY_POINT_GROUP, UnknownBehavior, "cams.behavior.Behavior", LIFECYCLE)
DRIVERS = Group(DRIVER_GROUP, UnknownDriver, "cams.drivers.driver.Driver", DRIVER_API)

installed_behaviors = BEHAVIORS.installed
load_behavior = BEHAVIORS.load
discover = BEHAVIORS.discover
behavior_classes = BEHAVIORS.classes
load_driver = DRIVERS.load
driver_classes = DRIVERS.classes
