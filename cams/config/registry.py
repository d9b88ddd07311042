"""The behaviour registry: the entry-point group ``cams.behaviors`` and what is installed in it.

Mission validation asks it which behaviours exist and what their tasks need, and
``cams behaviors`` which package brought each; it sits below the behaviour base
class (:mod:`cams.team.behavior`), so it knows a behaviour by its lifecycle
methods rather than by its base class.
"""

from __future__ import annotations

from dataclasses import dataclass
from importlib import metadata
from typing import Any

ENTRY_POINT_GROUP = "cams.behaviors"
#: The lifecycle a behaviour class must have (``cams.behavior.Behavior`` gives it).
LIFECYCLE = ("setup", "applicable", "start", "step", "stop")


class UnknownBehavior(LookupError):
    """A behaviour name that no installed package registers."""

    def __init__(self, name: str, installed: list[str]):
        self.behavior = name
        self.installed = installed
        listing = ", ".join(installed) if installed else "none"
        super().__init__(f"unknown behaviour {name!r} (installed: {listing})")


def installed_behaviors() -> dict[str, metadata.EntryPoint]:
    """Entry-point name → entry point, for every registered behaviour."""
    return {ep.name: ep for ep in metadata.entry_points(group=ENTRY_POINT_GROUP)}


_loaded: dict[str, type[Any]] = {}  # name -> class, once loaded: its module is imported for good


def load_behavior(name: str) -> type[Any]:
    """Import and return the behaviour class registered as ``name``.

    A class once loaded is kept: reading every installed package's entry points
    costs milliseconds, and a host's robots ask for each of their tasks.
    """
    if (cls := _loaded.get(name)) is not None:
        return cls
    installed = installed_behaviors()
    if name not in installed:
        raise UnknownBehavior(name, sorted(installed))
    cls = installed[name].load()
    if not (isinstance(cls, type) and all(callable(getattr(cls, m, None)) for m in LIFECYCLE)):
        raise TypeError(f"entry point {name!r} does not name a cams.behavior.Behavior subclass")
    _loaded[name] = cls
    return cls


@dataclass(frozen=True)
class Installed:
    """One registered behaviour: where it comes from, and its class or why it does not load."""

    name: str
    target: str  # the entry point's "module:Class"
    package: str  # the distribution that registers it
    version: str
    cls: type[Any] | None
    error: str | None  # one line, when the class cannot be loaded


def discover() -> list[Installed]:
    """Every registered behaviour, by name; a plug-in that fails to import says why."""
    found = []
    for name, ep in sorted(installed_behaviors().items()):
        dist = ep.dist
        cls, error = None, None
        try:
            cls = load_behavior(name)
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


def behavior_classes() -> dict[str, type[Any] | str]:
    """Behaviour name → its class, or the one-line reason it cannot be loaded."""
    return {b.name: b.cls if b.cls is not None else str(b.error) for b in discover()}
