"""Which process each robot of a ``cams run`` lives in: its own, or a ``cams host`` of several.

A robot process of its own costs a Python interpreter and a decode of every team
message; a host shares both among its robots but runs them one after the other
on one core. ``--robots-per-process auto`` (the default) weighs the two for the
fleet and the machine (:func:`choose`):

- on the field clock every robot keeps its own process: a host would run its
  robots' control steps in turn, and each must meet its own deadline;
- a robot whose behaviour or driver asks for isolation (``own_process = True``
  on the class) always has a process of its own;
- a lockstep team of up to :data:`ALONE_UP_TO` robots a core runs a process a
  robot (a small team's processes fit the cores);
- a bigger one shares the cores: one host a core, the robots spread evenly.

``1`` and ``N`` are fixed layouts, as before; the choice and its reason are
printed on ``cams run``'s first lines and recorded in ``meta.json`` (``processes``).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass

from cams.config.mission import Mission
from cams.config.registry import behavior_classes, driver_classes

AUTO = "auto"
HOST = "host.{}"  # a shared host's process and log name; a '.' is never in a robot id
ALONE_UP_TO = 2  # robots a core up to which a lockstep team runs a process a robot


@dataclass(frozen=True)
class Hosting:
    """The processes of one run: process name -> its robots, and why so."""

    processes: dict[str, list[str]]
    asked: str  # "auto" or the fixed number given
    why: str

    @property
    def host_of(self) -> dict[str, str]:
        """Robot id -> its shared host's name (robots alone in a process are not in it)."""
        return {rid: name for name, ids in self.processes.items() for rid in ids if name not in ids}

    def describe(self) -> str:
        """For the launcher's first lines."""
        hosts = sum(1 for name, ids in self.processes.items() if name not in ids)
        alone = len(self.processes) - hosts
        parts = [f"{alone} robot process(es)"] if alone else []
        parts += [f"{hosts} host process(es)"] if hosts else []
        return f"{' and '.join(parts)} (--robots-per-process {self.asked}: {self.why})"

    def meta(self) -> dict[str, object]:
        """What ``meta.json`` records under ``processes``."""
        return {"robots_per_process": self.asked, "why": self.why, "processes": self.processes}


def cores() -> int:
    """The cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def isolated(mission: Mission) -> list[str]:
    """Robots that ask for a process of their own (a behaviour's or driver's ``own_process``)."""
    behaviors, drivers = behavior_classes(), driver_classes()
    out = []
    for robot in mission.robots:
        classes = [behaviors.get(b) for b in robot.behaviors] + [drivers.get(robot.driver.name)]
        if any(getattr(c, "own_process", False) is True for c in classes):
            out.append(robot.id)
    return out


def choose(mission: Mission, per_process: int | str = AUTO, ncores: int | None = None) -> Hosting:
    """The processes for ``mission`` with ``per_process`` robots to one, or ``auto``."""
    ids = [r.id for r in mission.robots]
    if per_process != AUTO:
        n = int(per_process)
        if n < 1:
            raise ValueError(f"--robots-per-process expects auto or a number >= 1, found {n}")
        return Hosting(_chunks(ids, n), str(n), "fixed")
    ncores = ncores or cores()
    if mission.file.mission.clock == "wall":
        return Hosting(_chunks(ids, 1), AUTO, "the field clock: a process a robot")
    alone = isolated(mission)
    shared = [rid for rid in ids if rid not in alone]
    if len(shared) <= ALONE_UP_TO * ncores:
        return Hosting(_chunks(ids, 1), AUTO, f"{len(ids)} robot(s) on {ncores} core(s)")
    size = math.ceil(len(shared) / ncores)
    processes = _chunks(alone, 1) | _chunks(shared, size)
    why = f"{len(shared)} robots on {ncores} core(s): a host a core"
    if alone:
        why += f", {len(alone)} robot(s) alone as their plug-ins ask"
    return Hosting(processes, AUTO, why)


def _chunks(ids: list[str], size: int) -> dict[str, list[str]]:
    """``size`` robots to a process in their order (1: each robot its own, named by its id)."""
    if size == 1:
        return {rid: [rid] for rid in ids}
    chunks = [ids[i : i + size] for i in range(0, len(ids), size)]
    return {HOST.format(k + 1): chunk for k, chunk in enumerate(chunks)}
