"""The path-planner behaviour's engine, PP for one robot: plan → trajectory → track.

A :class:`Navigator` owns one robot's current trajectory, its D* Lite planner
and its tracking controller. The robot node (or a behaviour through it) calls,
per control step::

    nav.go_to(pose, goal, t)                   # once per goal: D* Lite + trajectory from rest
    wl, wr = nav.step(t, body.measured_pose(), dt)
    body.step(wl, wr, dt, roughness=...)        # or send the wheel rates to a real robot
    if nav.arrived(t, pose): ...

Replanning in the loop (paper §IV, DESIGN §4): when the map changes (a sensor
or a teammate reveals an obstacle), ``nav.update_map(new_site, t)`` updates the
one D* Lite kept per goal with the out-edges of the changed cells, all at once.
If the trajectory still to be driven crosses newly forbidden space, it replans
on the move when a lead can leave the reference in time (at its speed, or from a
rest it reaches anyway, such as the end of a turn in place); otherwise it inserts
a stop segment (ramp-down at a_max), replans from the cell where the robot comes
to rest, and appends a startup segment
(:mod:`cams.motion.replanning`). Either way the reference stays continuous and
the robot never waits for a plan. The returned :class:`ReplanResult` carries
what the events ``replanned``, ``stop_inserted`` and ``startup`` report.

Goal tolerance (:mod:`cams.motion.arrival`): once the reference rests at the
goal, :meth:`Navigator.step` checks the measured pose and drives corrective
trajectories until ``arrival`` is ``arrived`` or ``missed``. Time ``t`` is the
mission's (simulated) clock.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

import numpy as np

from cams.config.mission import PlannerSpec
from cams.config.robot_model import RobotModel
from cams.motion.arrival import ATTEMPTS, SETTLE, Arrival, residual, within
from cams.motion.control import TrackingController, error_posture
from cams.motion.geometry import chord_blocked, grid_lookup
from cams.motion.governor import Governor
from cams.motion.profile import TooFast
from cams.motion.replanning import (
    NO_JOIN,
    NO_WAY,
    WITHIN_REACH,
    ChordTest,
    Lead,
    ReplanResult,
    first_hit,
    free_cell,
    leads_at,
)
from cams.motion.segments import same_point
from cams.motion.trajectory import Trajectory, trajectory_from_path
from cams.planning import DStarLite, NoPath, Path, changed_cells, forbid, in_metres, site_edge_costs
from cams.world.kinematics import Pose, wheel_speeds
from cams.world.site import SiteMaps

__all__ = ["Arrival", "Navigator", "NoPath", "ReplanResult"]

JOIN_DISTANCE = 0.25  # m: a stopped reference this close to the robot is continued, not restarted


class Navigator:
    """Plans on a robot's site maps, builds the trajectory, and tracks it.

    Args:
        model: the robot description (limits, safe speeds, gains).
        site: the maps the robot believes (usually the prior map,
            ``site_maps(..., include_hidden=False)``); replace them with
            :meth:`set_site` or, incrementally while driving, :meth:`update_map`.
        weights: the mission's ``[planner]`` table (α₁, α₂, margins).
    """

    def __init__(self, model: RobotModel, site: SiteMaps, weights: PlannerSpec):
        """Start with no trajectory: :meth:`step` then holds the robot still."""
        self.model = model
        self.weights = weights
        self.controller = TrackingController(model)
        self.governor = Governor(model, weights)  # holds, stops and brakes the reference
        self.trajectory: Trajectory | None = None
        self.path: Path | None = None
        self.goal: tuple[float, ...] | None = None
        self.arrival: Arrival | None = None  # the goal checker's outcome (cams.motion.arrival)
        self._attempts = 0
        self._unreachable: str | None = None  # why the last replan found no way to the goal
        self.caps: np.ndarray | None = None  # the operator's speed limits, m/s a cell (inf: none)
        self._limit: Callable[[np.ndarray], np.ndarray] | None = None
        self.set_site(site)

    def set_site(self, site: SiteMaps) -> None:
        """Use new maps from scratch for the next :meth:`go_to` (drops the D* Lite search)."""
        self._use(site)
        self._cost: np.ndarray | None = None
        self._dstar: DStarLite | None = None

    def _use(self, site: SiteMaps) -> None:
        self.site = site
        res, origin = site.terrain.resolution, site.terrain.origin
        self._forbidden = grid_lookup(site.forbidden, res, origin, outside=True)
        self._slow = grid_lookup(site.slow_zone, res, origin)
        self._rough = grid_lookup(site.rough_patch, res, origin)

    def _edge_cost(self) -> np.ndarray:
        """The site's edge costs, this navigator's own copy: update_map blocks cells in it."""
        if self._cost is None:
            self._cost = site_edge_costs(self.site, self.model, self.weights).copy()
        return self._cost

    def _planner(self, start: tuple[int, int], goal: tuple[int, int]) -> DStarLite:
        """The goal's D* Lite, its start moved to ``start``; a new search for a new goal."""
        if self._dstar is None or self._dstar.goal != goal:
            self._dstar = DStarLite(self._edge_cost(), start, goal)
        elif self._dstar.start != start:
            self._dstar.move_start(start)
        return self._dstar

    def _cell(self, xy) -> tuple[int, int]:
        return self.site.terrain.world_to_cell(float(xy[0]), float(xy[1]))

    def go_to(self, pose: Pose, goal: tuple[float, ...], t: float) -> Trajectory:
        """Plan from ``pose`` (at rest) to goal (x, y) or (x, y, θ) and start at time t.

        Raises :class:`cams.planning.NoPath` (naming both points and why) when the
        goal cannot be reached; ValueError for a point off the terrain. If the last
        trajectory has come to rest near ``pose`` (after :meth:`stop`), the new one
        continues it with a startup segment.
        """
        if len(goal) not in (2, 3):
            raise ValueError(f"goal must be (x, y) or (x, y, theta); found {goal!r}")
        old = self.trajectory
        joined = (
            old is not None
            and t >= old.t_end
            and math.dist(old.end_pose[:2], pose[:2]) <= JOIN_DISTANCE
        )
        start = old.end_pose if joined else pose
        try:
            path = self._planner(self._cell(start), self._cell(goal)).plan()
        except NoPath as exc:
            raise in_metres(exc, start[:2], goal[:2]) from None
        self.goal = tuple(goal)
        self.arrival, self._attempts, self._unreachable = None, 0, None
        self.trajectory = self._follow(path, start, t, old.rest_until(t) if joined else None)
        return self.trajectory

    def _follow(
        self, path: Path, start: Pose, t: float, stopped: Trajectory | None, via_first: bool = False
    ) -> Trajectory:
        """Trajectory along ``path`` from ``start``; from ``stopped``'s rest with a startup.

        The exact ends replace the end cells' centres: each lies in its (free) end
        cell, so the chords stay in free cells. ``via_first`` keeps the first cell's
        centre (the path starts beside the robot, not under it).
        """
        assert self.goal is not None
        xs, ys = self.site.terrain.cell_to_world(path.cells[:, 0], path.cells[:, 1])
        centres = np.column_stack([xs, ys])
        points = np.vstack([start[:2], centres[0 if via_first else 1 : -1], self.goal[:2]])
        options = self._options()
        self.path = path
        if stopped is not None:
            return stopped.startup(points[1:], self.model, **options)
        self.controller.reset()
        return trajectory_from_path(points, self.model, start_theta=start[2], t0=t, **options)

    def _options(self) -> dict:
        """What trajectory_from_path needs of the goal and the maps."""
        assert self.goal is not None
        return dict(
            goal_theta=self.goal[2] if len(self.goal) == 3 else None,
            slow_zone_fn=self._slow,
            rough_fn=self._rough,
            speed_fn=self._limit,
            forbidden_fn=self._forbidden,
            tolerance=0.5 * self.site.terrain.resolution,
        )

    def update_map(self, site: SiteMaps, t: float, caps: np.ndarray | None = None) -> ReplanResult:
        """Take new maps at time t; replan if the path still to be driven is now blocked.

        ``caps`` (m/s a cell, inf where none) replaces the speed limits: a trajectory
        still to be driven through a cell whose cap fell is re-timed as a blocked one
        is replanned (the same path, its profile under the new caps); a cap lifted
        counts from the next plan on.

        The one D* Lite of the current goal gets the changed cells' out-edges
        (when the maps only gained forbidden cells the edge costs are blocked in
        place, else rebuilt and compared) and its start moves to where the robot
        is. A blocked trajectory is replanned on the move when a lead works
        (:func:`~cams.motion.replanning.leads_at`, nearest first): D* Lite from the
        lead's end cell, and a new trajectory that keeps the reference up to the
        lead and goes on at its speed, or from its rest. Else a
        stop segment ramps down at a_max from the reference at t, D* Lite replans
        from the cell where the robot comes to rest, and a startup segment leads
        onto the revised path; if it comes to rest inside forbidden space
        (obstacle within the stopping distance), the replan starts from the
        nearest free cell and the startup first backs out to it.
        """
        self.governor.settle(self)  # the reference in mission time before it is cut
        old = self.site
        newly = site.forbidden & ~old.forbidden
        slower = self._slower(caps)
        traj = self.trajectory
        hit = None
        if traj is not None and self.goal is not None and t < traj.t_end:
            hits = [first_hit(traj, t, traj.t_end, m, site) for m in (newly, slower)]
            hit = min((h for h in hits if h is not None), default=None)
        if hit is None:
            self._apply(site, old, newly, traj, t)
            return ReplanResult(cells=int(newly.sum()))
        assert traj is not None and self.goal is not None
        leads, reason = leads_at(
            traj, t, self.model, hit, site.terrain.resolution, _chord_test(site)
        )
        stop = traj.insert_stop(t, self.model)
        rest_cell = free_cell(site.forbidden, self._cell(stop.end_pose))
        cells = [self._cell(lead.start) for lead in leads]
        leads = [lead for lead, c in zip(leads, cells, strict=True) if not site.forbidden[c]]
        cells = [c for c in cells if not site.forbidden[c]]
        before = {c: self._cost_from(c) for c in {*cells, rest_cell}}
        prep = self._apply(site, old, newly, traj, t, moved=True)
        goal_cell = self._cell(self.goal)
        x0, y0 = traj.sample(t)[:2]
        base = dict(cells=int(newly.sum()), stop_t=t, stop_xy=(x0, y0), goal_cell=goal_cell)
        tic = time.perf_counter()
        for i, (lead, cell) in enumerate(zip(leads, cells, strict=True)):
            try:
                path = self._planner(cell, goal_cell).plan()
                self.trajectory = self._join(lead, path)
            except (NoPath, TooFast) as exc:
                if i == 0 and reason is None:  # why it could not go on from t
                    reason = NO_WAY if isinstance(exc, NoPath) else NO_JOIN
                continue
            return ReplanResult(
                **base,
                start_cell=cell,
                cost_before=before[cell],
                cost_after=path.cost,
                seconds=prep + time.perf_counter() - tic,
                expanded=path.expanded,
                on_the_move=True,
                join=lead.join,
                t_lead=lead.rows[-1].t,
            )
        rest = stop.end_pose
        result = dict(
            **base,
            stopped=True,
            stopped_short=first_hit(stop, t, stop.t_end, newly, site) is not None,
            rest_t=stop.t_end,
            rest_xy=rest[:2],
            start_cell=rest_cell,
            cost_before=before[rest_cell],
            reason=reason or WITHIN_REACH,
        )
        self.trajectory = stop
        try:
            path = self._planner(rest_cell, goal_cell).plan()
        except NoPath as exc:
            why = self._unreachable = str(in_metres(exc, rest[:2], self.goal[:2]))
            return ReplanResult(**result, seconds=prep + time.perf_counter() - tic, unreachable=why)
        seconds = prep + time.perf_counter() - tic
        self.trajectory = self._follow(
            path, rest, stop.t_end, stop, via_first=rest_cell != self._cell(rest)
        )
        return ReplanResult(**result, cost_after=path.cost, seconds=seconds, expanded=path.expanded)

    def _slower(self, caps: np.ndarray | None) -> np.ndarray:
        """Take the speed limits ``caps`` (if given); the cells whose cap fell."""
        if caps is None:
            return np.zeros(self.site.forbidden.shape, bool)
        before = self.caps if self.caps is not None else np.full(caps.shape, np.inf)
        res, origin = self.site.terrain.resolution, self.site.terrain.origin
        self.caps, self._limit = caps, grid_lookup(caps, res, origin, outside=np.inf)
        return caps < before

    def _cost_from(self, cell: tuple[int, int]) -> float | None:
        """Optimal cost from ``cell`` to the goal on the current map (inf if none reaches)."""
        if self._dstar is None:
            return None
        try:
            return self._planner(cell, self._dstar.goal).plan().cost
        except NoPath:
            return math.inf

    def _apply(
        self,
        site: SiteMaps,
        old: SiteMaps,
        newly: np.ndarray,
        traj: Trajectory | None,
        t: float,
        moved: bool = False,
    ) -> float:
        """Use ``site``; give D* Lite the changed edge costs in one update; its wall time.

        Unless the caller moves the start itself (``moved``), it moves to the reference at t.
        """
        self._use(site)
        tic = time.perf_counter()
        if self._cost is not None:
            same_ground = (
                site.terrain is old.terrain
                and site.roughness is old.roughness
                and not (old.forbidden & ~site.forbidden).any()
            )
            if same_ground:
                changed = forbid(self._cost, newly, self.weights.corner_cutting)
            else:
                fresh = site_edge_costs(site, self.model, self.weights).copy()
                changed, self._cost = changed_cells(self._cost, fresh), fresh
            if self._dstar is not None:
                if traj is not None and not moved:
                    self._dstar.move_start(self._cell(traj.sample(t)[:2]))
                self._dstar.update(self._cost, changed)
        return time.perf_counter() - tic

    def _join(self, lead: Lead, path: Path) -> Trajectory:
        """The reference up to the lead's end, then on (chord or from rest) onto ``path``."""
        assert self.goal is not None
        xs, ys = self.site.terrain.cell_to_world(path.cells[:, 0], path.cells[:, 1])
        last = lead.rows[-1]
        chord = [] if lead.end is None else [lead.end]
        points = np.vstack(
            [[last.x, last.y], *chord, np.column_stack([xs, ys])[1:-1], self.goal[:2]]
        )
        new = trajectory_from_path(
            points, self.model, start_theta=last.theta, lead=lead.rows, **self._options()
        )
        self.path = path
        return new

    def step(self, t: float, measured_pose: Pose, dt: float) -> tuple[float, float]:
        """Wheel rates (ω_L, ω_R) for this control step: track the reference at time t.

        The reference is sampled at the governor's time (:mod:`cams.motion.governor`):
        t itself while the robot keeps up, held while it lags; the governor may
        also stop the reference, replan from the pose or brake the command.
        Without a trajectory the command ramps down to rest within the limits.
        Once the reference has come to rest the goal checker runs (:meth:`_check_goal`).
        """
        tr = self.governor.clock(self, t, measured_pose, dt)
        traj = self.trajectory
        self._check_goal(tr, measured_pose)
        if self.trajectory is not traj:  # a corrective trajectory, from t
            tr = t
        traj = self.trajectory
        ref = self.governor.sample(traj, tr) if traj is not None else (*measured_pose, 0.0, 0.0)
        v, omega = self.governor.command(self, t, ref, measured_pose, dt)
        return wheel_speeds(v, omega, self.model)

    def replan_from(self, pose: Pose, t: float) -> None:
        """From rest at ``pose`` (the governor stopped the reference): PP on to the goal.

        Like the goal checker's corrective trajectory, but always by way of the
        centre of the (nearest free) cell the robot stands in, so a robot stopped
        beside forbidden space leaves it inside free cells; with no way left, the
        goal is missed.
        """
        if self.goal is None:
            return
        if math.dist(pose[:2], self.goal[:2]) <= self.model.tracking.goal_tolerance.xy:
            self._correct(pose, t)  # only the turn to the goal heading is left
            return
        start = free_cell(self.site.forbidden, self._cell(pose))
        try:
            path = self._planner(start, self._cell(self.goal)).plan()
        except NoPath as exc:
            self._unreachable = str(in_metres(exc, pose[:2], (self.goal[0], self.goal[1])))
            return
        self.trajectory = self._follow(path, pose, t, None, via_first=True)  # via its cell

    def error(self, t: float, pose: Pose) -> Pose:
        """Error posture (5) of ``pose`` against the reference at time t."""
        if self.trajectory is None:
            return 0.0, 0.0, 0.0
        return error_posture(self.trajectory.sample(t)[:3], pose)

    def arrived(self, t: float, pose: Pose) -> bool:
        """Whether the reference has reached its final rest and ``pose`` is within tolerance.

        The tolerance is the robot file's ``[tracking] goal_tolerance``; heading
        counts only if the goal gave one (x, y, θ). Once the goal checker has
        decided (``arrival``), that decision stands; a first yes here decides it.
        """
        if self.trajectory is None or self.goal is None or t < self.trajectory.t_end:
            return False
        if self.arrival is not None:
            return self.arrival.status == "arrived"
        if not within(self.model.tracking.goal_tolerance, self.goal, pose):
            return False
        self.arrival = Arrival("arrived", t, *residual(self.goal, pose), self._attempts)
        return True

    def _check_goal(self, t: float, pose: Pose) -> None:
        """The goal checker: decide ``arrived``, correct from ``pose``, or decide ``missed``.

        Runs once the reference has come to rest at the goal and the outcome is still open. A
        pose outside tolerance first gets the law's last word (until the robot
        stands, or :data:`SETTLE` seconds); then PP plans from the measured pose
        and drives a corrective trajectory, at most :data:`ATTEMPTS` times.
        """
        traj, goal = self.trajectory, self.goal
        if traj is None or goal is None or self.arrival is not None or t < traj.t_end:
            return
        if not same_point(traj.end_pose, goal):  # a stop is no arrival
            if self._unreachable is not None:  # a replan found no way: missed, now at rest
                self.arrival = Arrival(
                    "missed", t, *residual(goal, pose), self._attempts, self._unreachable
                )
            return
        distance, heading = residual(goal, pose)
        if within(self.model.tracking.goal_tolerance, goal, pose):
            self.arrival = Arrival("arrived", t, distance, heading, self._attempts)
            return
        standing = self.controller.v == 0.0 and self.controller.omega == 0.0
        if not standing and t < traj.t_end + SETTLE:
            return
        reason = f"still outside the goal tolerance after {ATTEMPTS} corrective attempts"
        if self._attempts < ATTEMPTS:
            self._attempts += 1
            try:
                self._correct(pose, t)
                return
            except NoPath as exc:
                reason = str(in_metres(exc, pose[:2], goal[:2]))
        self.arrival = Arrival("missed", t, distance, heading, self._attempts, reason)

    def _correct(self, pose: Pose, t: float) -> None:
        """A corrective trajectory from the measured pose, at rest, to the goal.

        Planned with the goal's D* Lite from the pose's cell (the nearest free cell
        if the pose lies in a margin), so it keeps out of forbidden space. Within
        the position tolerance only the final turn to the goal heading is driven.
        """
        assert self.goal is not None
        if math.dist(pose[:2], self.goal[:2]) <= self.model.tracking.goal_tolerance.xy:
            self.controller.reset()
            self.trajectory = trajectory_from_path(
                np.array([pose[:2]]), self.model, start_theta=pose[2], goal_theta=self.goal[2], t0=t
            )
            return
        cell = self._cell(pose)
        start = free_cell(self.site.forbidden, cell)
        path = self._planner(start, self._cell(self.goal)).plan()
        self.trajectory = self._follow(path, pose, t, None, via_first=start != cell)

    def stop(self, t: float) -> Trajectory | None:
        """Insert a stop segment at time t: ramp down to rest at a_max along the path."""
        self.governor.settle(self)
        if self.trajectory is not None:
            self.trajectory = self.trajectory.insert_stop(t, self.model)
        return self.trajectory

    # -- traffic (cams.runtime.traffic): wait for a teammate, step aside, go on -----------
    def resume(self, pose: Pose, t: float, accept: Callable[[Trajectory], bool]) -> bool:
        """From rest, plan on to the goal again; keep the new trajectory only if ``accept`` it.

        False (and nothing changed) if no way reaches the goal on the current maps
        or ``accept`` refuses the trajectory; a stop is never turned into a miss.
        """
        return self._try(pose, self.goal, t, accept)

    def detour(self, pose: Pose, via: tuple[float, float], t: float) -> bool:
        """From rest, drive to ``via`` and rest there, the goal kept (a robot stepping aside)."""
        return self._try(pose, via, t, lambda _: True)

    def waive(self) -> None:
        """The last replan found no way past teammates: wait for them, do not miss the goal."""
        self._unreachable = None

    def _try(self, pose: Pose, to: tuple[float, ...] | None, t: float, accept) -> bool:
        if to is None:
            return False
        kept = self.trajectory, self.path, self.goal, self.arrival, self._attempts
        try:
            new = self.go_to(pose, to, t)
        except ValueError:  # NoPath, or a point off the grid
            new = None
        self.goal = kept[2]  # a detour keeps the goal: its rest is no arrival
        if new is None or not accept(new):
            self.trajectory, self.path, self.goal, self.arrival, self._attempts = kept
            return False
        return True


def _chord_test(site: SiteMaps) -> ChordTest:
    """Whether a chord (or the cell it ends in) meets forbidden space on ``site``."""
    res, origin = site.terrain.resolution, site.terrain.origin
    forbidden = grid_lookup(site.forbidden, res, origin, outside=True)
    return lambda a, b: chord_blocked(np.array(a), np.array(b), forbidden, res / 8.0)
