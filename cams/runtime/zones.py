"""Zones the operator closes and opens while a mission runs, on one robot's map.

A zone mission control accepted (``control/tasks``, ``close``: :mod:`cams.runtime.orders`)
becomes forbidden on the robot's map as a mission file's prohibited zone is, grown by
the planner's margin ``epsilon`` ([planner]): the cells join what the robot knows
(``known``) and PP replans on the move where the path still to be driven crosses them
(D* Lite, a stop segment if no lead works: :meth:`cams.runtime.robot_node.RobotNode.remap`).
A robot that stands inside the zone as it closes stops and holds (event
``zone_hold``, the all-stop's hold: :mod:`cams.runtime.link`) until ``cams release`` or
the zone opens. An opened zone's cells are what they were before it closed (other
zones closed still count). A task whose goal lies in a closed zone fails for the robot
that finds it unreachable, as any unreachable goal does.

A speed limit (``limit``: a polygon and V m/s) caps the reference speed at V inside
the polygon grown by ``epsilon`` (the lowest of overlapping limits counts): PP
re-times the trajectory still to be driven on the move where it enters a cell whose
cap fell (:meth:`cams.motion.navigation.Navigator.update_map`). ``open`` lifts it;
a lifted limit counts from the robot's next plan on.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from cams.config.mission import Mission, Zone
from cams.world.site import SiteMaps, zone_mask

log = logging.getLogger("cams.robot")


@dataclass
class Closed:
    """One closed zone on this robot's map: its cells, and what they were before."""

    mask: np.ndarray
    before: np.ndarray  # ``known`` on the mask's cells when it closed


class RobotZones:
    """The zones part of :class:`cams.runtime.robot_process.RobotProcess` (a mixin)."""

    _mission: Mission
    prior: SiteMaps
    known: np.ndarray
    link: Any  # cams.runtime.link.Link
    closed: dict[str, Closed]
    limits: dict[str, tuple[np.ndarray, float]]  # zone id -> its cells, its cap (m/s)
    held_by: str | None  # the zone this robot stood in when it closed (None: none)
    emit: Callable[..., None]
    remap: Callable[..., None]
    pose: Any

    def close_zone(self, zone: str, polygon: Sequence[Sequence[float]]) -> None:
        """Forbid the zone on the map and replan; stop and hold if standing inside it."""
        if zone in self.closed:
            return
        shaped = Zone(id=zone, shape="polygon", points=[tuple(p) for p in polygon])
        mask = zone_mask(self.prior.terrain, [shaped], self._mission.file.planner.epsilon)
        self.closed[zone] = Closed(mask, self.known[mask].copy())
        inside = bool(self.prior.at(zone_mask(self.prior.terrain, [shaped]), *self.pose[:2]))
        self.emit("zone_closed", task=None, zone=zone, inside=inside)
        if inside and not self.link.stopped:
            self.held_by, self.link.stopped = zone, True
            log.warning("zone %s closed around this robot: holding until released", zone)
            self.emit("zone_hold", task=None, zone=zone)
        self.known |= mask
        self.remap()

    def limit_zone(self, zone: str, polygon: Sequence[Sequence[float]], speed: float) -> None:
        """Cap the reference speed at ``speed`` inside the zone; re-time the way ahead."""
        if zone in self.limits:
            return
        shaped = Zone(id=zone, shape="polygon", points=[tuple(p) for p in polygon])
        mask = zone_mask(self.prior.terrain, [shaped], self._mission.file.planner.epsilon)
        self.limits[zone] = (mask, speed)
        self.emit("zone_limited", task=None, zone=zone, speed=speed)
        self.remap(self._caps())

    def _caps(self) -> np.ndarray:
        """Every limit's cap on its cells, the lowest where they overlap (inf: none)."""
        caps = np.full(self.known.shape, np.inf)
        for mask, speed in self.limits.values():
            caps[mask] = np.minimum(caps[mask], speed)
        return caps

    def open_zone(self, zone: str) -> None:
        """Give the zone's cells back (as they were before it closed) and replan."""
        if self.limits.pop(zone, None) is not None:
            self.emit("zone_opened", task=None, zone=zone)
            self.remap(self._caps())
            return
        closed = self.closed.pop(zone, None)
        if closed is None:
            return
        still = np.zeros_like(closed.mask)
        for other in self.closed.values():
            still |= other.mask
        self.known[closed.mask] = closed.before | still[closed.mask]
        self.emit("zone_opened", task=None, zone=zone)
        if self.held_by == zone:
            self.held_by = None
            if self.link.stopped:  # not released by the operator meanwhile
                self.link.stopped = False
                self.emit("released", task=None, by="zone")
        self.remap()
