"""A robot's traffic rules: it keeps ``separation`` from every teammate, moving or not.

Each tick, before its behaviour steps, a robot that is driving compares its own
reference over the next seconds with every teammate's predicted motion
(:mod:`cams.motion.traffic`, from their activities), and whoever comes closer
than the two footprints plus ``separation`` (while getting closer) is a conflict:

- **a teammate standing still** (parked, working, waiting, lost or silent) is an
  obstacle: PP replans around its body with D* Lite (the paper's stop and
  startup segments where it must stop first). If no way goes round — a
  corridor, or the goal itself under it — the robot stops and waits for it
  (``waiting_for``, with the way it wants to take, ``route``);
- **a teammate on the move** with the right of way (listed earlier in the
  mission file) is let past: the robot stops (a stop segment) and goes on,
  with a startup segment, once its way is clear of the other's;
- **any teammate within the stopping distance** makes it brake at once,
  whatever the right of way (the collision monitor).

A robot that a teammate waits for steps aside — unless it is working in place —
when that teammate has the right of way, or when it has nowhere to go itself or
has stood :data:`PATIENCE` seconds: to the nearest cell out of the other's route,
rests there until the other no longer waits for it, and goes on; boxed in, it
squeezes past the others' separation (never their bodies), or tries again. A stopped robot retries
every :data:`RETRY` seconds; one that has waited :data:`DEADLOCK` seconds says so
(a ``deadlock`` event) and keeps trying. Everything it decides on comes from the
lockstep's team messages, so a seeded mission stays repeatable.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from cams.config.traffic import ON, traffic_mode
from cams.motion.traffic import (
    MARGIN,
    Mate,
    ahead_of,
    band,
    coasting,
    densify,
    discs,
    nearest,
    refuge,
)
from cams.motion.trajectory import Trajectory
from cams.net.messages import MAX_ROUTE, Activity
from cams.runtime.passage import Passage, Stretch
from cams.world.site import SiteMaps

RETRY = 0.5  # s between a stopped robot's tries to go on
DEADLOCK = 30.0  # s of waiting after which a robot reports a deadlock
PATIENCE = 10.0  # s a stopped robot stands before it makes way for one without the right of way
STEP = 0.2  # s between the samples of a conflict check
LOOK = 3.0  # s: the shortest look-ahead (at least twice the stopping time)
CLOSING = 0.01  # m: a gap must shrink by this over the look-ahead to count as closing in
MOUTH = 1.0  # how many times ``keep`` from a one-lane passage a robot waits to enter it


class Traffic:
    """One robot's view of its teammates' bodies and what it does about them."""

    def __init__(self, node: Any):  # a RobotNode (which imports this module)
        self.node = node
        self.on = traffic_mode() == ON
        mission, me = node.mission, node.id
        model = node.model
        self.radius = model.geometry.footprint_radius
        self.separation = model.safety.separation
        self.rank = [r.id for r in mission.robots].index(me)
        self.look = max(LOOK, 2.0 * model.limits.v_max / model.limits.a_max)
        rates = [s.rho for s in node.alliance.sets.values()]
        self.period = 1.0 / min(rates) if rates else 0.5  # s between its activities at most
        self.mates: dict[str, Mate] = {}
        for rank, r in enumerate(mission.robots):
            if r.id != me:
                m = mission.model_of(r.id)
                self.mates[r.id] = Mate(
                    r.id,
                    m.geometry.footprint_radius,
                    m.safety.separation,
                    rank,
                    pose=(float(r.start[0]), float(r.start[1])),
                )
        self._xy = np.array([m.pose for m in self.mates.values()]).reshape(-1, 2)  # as heard
        self._row = {rid: i for i, rid in enumerate(self.mates)}
        self._extent = np.zeros(len(self.mates))  # how far each one's prediction reaches
        self._reach = max((self.reach(m) for m in self.mates.values()), default=0.0)
        self.held: str | None = None  # why it stands: yield, wait, aside, brake, passage
        self.waiting_for: str | None = None  # the teammate it yields to, waits for or avoids
        self.route = np.empty((0, 2))  # the way it wants to take while it waits
        self.since = 0.0  # when it stopped
        self.reported = False  # its deadlock was reported
        self._retry = 0.0
        self._mine: Trajectory | None = None  # the reference this layer last set
        self._avoided: Trajectory | None = None  # the reference last replanned round teammates
        self.idle_aside = False  # stepping aside with no task: the node drives PP itself
        self.stuck = False  # its last try to step aside found no room
        res = node.navigator.site.terrain.resolution
        reach = 2.0 * self.radius + self.separation + MARGIN  # to a teammate of its size
        self.passage = Passage(need=reach + res, keep=reach + res, mouth=MOUTH * (reach + res))
        self._stretch: Stretch | None = None  # the passage it waits to enter

    # -- what it hears -----------------------------------------------------------------
    def hear(self, a: Activity) -> None:
        """A teammate's activity: where it is, where it will be, whom it waits for."""
        mate = self.mates.get(a.robot)
        if mate is not None:
            pose = mate.pose if a.pose is None else (a.pose[0], a.pose[1])
            mate.hear(a.t, pose, a.ahead, a.ahead_dt, a.waiting_for, a.route, a.immobile)
            row = self._row[a.robot]
            self._xy[row] = mate.pose
            self._extent[row] = float(nearest(mate.ahead, np.array([mate.pose])).max(initial=0.0))

    def lost(self, robot: str) -> None:
        """A teammate's token went away: its body stays where it may have stopped."""
        if robot in self.mates:
            self.mates[robot].lost = True

    def reach(self, mate: Mate) -> float:
        """Centre distance this robot keeps from ``mate``: footprints, separation, a margin."""
        return self.radius + mate.radius + max(self.separation, mate.separation) + MARGIN

    def keep(self, mate: Mate) -> float:
        """The radius of ``mate``'s body on the map: ``reach`` and a cell, so paths keep out."""
        return self.reach(mate) + self.node.navigator.site.terrain.resolution

    def activity(self, now: float) -> dict[str, Any]:
        """The traffic fields of this robot's activity at ``now``."""
        ahead, dt = ahead_of(self.node.navigator.trajectory, now, self.period)
        moving = self.node.driver.odometry()
        if not ahead and abs(moving.v) > 0.01:  # driven without PP (a plug-in): as it goes now
            ahead, dt = coasting(self.node.driver.where(), moving.v, moving.omega, self.period)
        waiting = self.waiting_for if self.held == "wait" else None
        route = self.route[:: max(1, -(-len(self.route) // MAX_ROUTE))][:MAX_ROUTE]
        return dict(
            ahead=ahead,
            ahead_dt=dt,
            waiting_for=waiting,
            route=route.tolist() if waiting else [],
            immobile=self.node.immobile,
        )

    def taken(self, points: np.ndarray) -> np.ndarray:
        """Which of ``points`` a still teammate's body covers (a standoff may not be there)."""
        now, out = self.node.time, np.zeros(len(points), dtype=bool)
        for mate in self.mates.values():
            if mate.still(now):
                out |= nearest(points, mate.body(now)) < self.keep(mate)
        return out

    # -- one tick ----------------------------------------------------------------------
    def tick(self, now: float) -> None:
        """Check the way ahead and act on it (the module docstring's rules)."""
        if not self.on or self.node.collided:
            return
        nav = self.node.navigator
        if self.node.idle and not self.driving:
            self.node.drive(0.0, 0.0)  # a step aside with no task is over: wheels to rest
        if self.node.idle and not self.idle_aside:  # standing with nothing to do
            if self.held is not None:
                self._go_on("no task")
            if now >= self._retry and (asker := self._asked(now)) is not None:
                self._retry = now + RETRY
                self._step_aside(now, asker, idle=True)
            return
        if nav.trajectory is not self._mine and self.held is not None:
            self._go_on("the behaviour moved on")  # a new leg or a dropped task
        moving = nav.trajectory is not None and now < nav.trajectory.t_end
        found = self._scan(nav.trajectory, now) if moving and self.held in (None, "aside") else None
        if found is not None and found[0] == "touch":  # the collision monitor
            self._hold(now, "brake", found[1].id)
            return
        if self.held == "aside" and moving:
            return  # on its way out
        if self.held is not None:
            if now >= self._retry:
                self._retry = now + RETRY
                self._try_on(now)
            return
        if self._navigating(now) and (asker := self._asked(now)) is not None:
            self._hold(now, "brake", asker)  # at rest, it steps aside
            return
        if self._navigating(now):
            if (kept := self._keeper(nav.trajectory, now, nav.site, entering=True)) is not None:
                self._stretch = kept[0]
                self._hold(now, "passage", kept[1].id)
                return
            self._check(now, found)

    def _navigating(self, now: float) -> bool:
        nav = self.node.navigator
        return nav.trajectory is not None and nav.goal is not None and now < nav.trajectory.t_end

    def _times(self, now: float) -> np.ndarray:
        return now + np.arange(0.0, self.look + 0.5 * STEP, STEP)

    def _scan(self, traj: Trajectory, now: float) -> tuple[str, Mate] | None:
        """The first teammate ``traj`` runs into, and how.

        ``touch``: the collision monitor's — within the margin of touching it
        before the robot could stop, whatever else; else the first of ``still``
        (a teammate standing in the way), ``brake`` (one on the move, met within
        the stopping time, a tick and a retry) and ``yield`` (one with the right
        of way, met later). A teammate only counts while the gap closes.
        """
        times = self._times(now)
        ref = traj.samples(times)
        own = ref[:, :2]
        stop = float(np.abs(ref[:, 3]).max()) / self.node.model.limits.a_max + 2 * STEP
        soon = times <= now + stop
        first: tuple[float, str, Mate] | None = None
        travel = float(np.hypot(*(own - own[0]).T).max())
        far = np.hypot(*(self._xy - own[0]).T) > self._reach + travel + self._extent + 1.0
        for mate, skip in zip(self.mates.values(), far.tolist(), strict=True):
            if skip:
                continue
            still = mate.still(now)
            d = nearest(own, mate.body(now)) if still else np.hypot(*(own - mate.at(times)).T)
            if d.min() >= d[0] - CLOSING:
                continue  # not closing in
            if (d[soon] < self.radius + mate.radius + MARGIN).any():
                return "touch", mate
            hit = np.flatnonzero(d < self.reach(mate))
            if not len(hit):
                continue
            t = times[hit[0]]
            if still:
                kind = "still"
            elif t - now <= stop + RETRY:
                kind = "brake"
            else:
                kind = "yield" if mate.rank < self.rank else "free"
            if kind != "free" and (first is None or t < first[0]):
                first = (t, kind, mate)
        return None if first is None else (first[1], first[2])

    def _keeper(
        self, traj: Trajectory, now: float, site: SiteMaps, entering: bool = False
    ) -> tuple[Stretch, Mate] | None:
        """The one-lane stretch ``traj`` is about to enter and who keeps it, if one does.

        ``site``: the robot's own map, without its teammates' bodies (they are no walls).
        ``entering``: only a stretch whose mouth is still ahead (a robot already in
        it drives on; the local rules see to what it meets there).
        """
        stretch = self.passage.ahead(traj, site, now)
        if stretch is None or stretch.t_mouth > now + self.look:
            return None
        if entering and stretch.t_mouth <= now:
            return None
        mate = self.passage.against(
            stretch, list(self.mates.values()), self._here(), self.rank, now
        )
        return None if mate is None else (stretch, mate)

    def _here(self) -> tuple[float, float]:
        x, y = self.node.pose[:2]
        return float(x), float(y)

    def _clear(self, traj: Trajectory, now: float, site: SiteMaps) -> bool:
        """Whether ``traj`` meets no teammate and enters no passage of ``site`` kept against it."""
        return self._scan(traj, now) is None and self._keeper(traj, now, site) is None

    def _check(self, now: float, found: tuple[str, Mate] | None) -> None:
        nav = self.node.navigator
        if found is None:
            return
        kind, mate = found
        if kind == "still" and nav.trajectory is self._avoided:
            return  # replanned round it already: what is left is the stop it could not help
        if kind == "still":
            self._avoid(now, mate)
        else:
            self._hold(now, kind, mate.id)

    # -- acting ------------------------------------------------------------------------
    def _team_site(self, now: float, touching: bool = False) -> SiteMaps:
        """The robot's belief with every still teammate's body forbidden.

        Each body is ``keep`` in radius, or with ``touching`` only what it takes not
        to touch (both footprints and the margin): room to squeeze out of a jam;
        never so large that it covers the robot's own cell (it may start close).
        """
        base = self.node.navigator.site
        t = base.terrain
        mask = base.forbidden.copy()
        here = np.array([t.cell_to_world(*t.world_to_cell(*self.node.pose[:2], clip=True))])
        for mate in self.mates.values():
            if mate.still(now):
                body = mate.body(now)
                touch = self.radius + mate.radius + MARGIN + 0.5 * t.resolution  # the monitor's, +
                r = touch if touching else self.keep(mate)
                r = min(r, float(nearest(here, body)[0]) - 1e-3)  # never over its own cell
                mask |= discs(t, body, max(r, 0.0))
        return dataclasses.replace(base, forbidden=mask)

    def _avoid(self, now: float, mate: Mate) -> None:
        """Replan around still teammates; with no way round, stop and wait for ``mate``."""
        node, nav = self.node, self.node.navigator
        base = nav.site
        route = nav.trajectory.samples(np.arange(now, nav.trajectory.t_end, 1.0))[:, :2]
        result = nav.update_map(self._team_site(now), now)
        for kind, fields in result.events():
            if kind != "unreachable":  # not for good: it waits for the teammate instead
                node.emit(kind, teammate=mate.id, **fields)
        if result.unreachable is not None:
            nav.waive()
            self.route = route
            self._held(now, "wait", mate.id)
        nav.update_map(base, now)  # the bodies are not the map: they move
        self._mine = nav.trajectory if self.held else None
        self._avoided = nav.trajectory

    def _hold(self, now: float, why: str, mate: str) -> None:
        nav = self.node.navigator
        self.route = nav.trajectory.samples(np.arange(now, nav.trajectory.t_end, 1.0))[:, :2]
        nav.stop(now)
        self._held(now, why, mate)

    def _held(self, now: float, why: str, mate: str) -> None:
        if self.held is None:
            self.since, self.reported = now, False
        self.held, self.waiting_for = why, mate
        self._retry = now + RETRY
        self._mine = self.node.navigator.trajectory
        self.node.emit("traffic_stop", reason=why, teammate=mate)

    def _go_on(self, how: str) -> None:
        self.node.emit(
            "traffic_go", reason=how, teammate=self.waiting_for, waited=self.node.time - self.since
        )
        self.held = self.waiting_for = None
        self.idle_aside = False
        self.route = np.empty((0, 2))
        self._mine = None

    def _asked(self, now: float) -> str | None:
        """A teammate that waits for this robot and that it must make way for.

        One with the right of way, always; one without, only if this robot has
        nowhere to go or has itself stood :data:`PATIENCE` seconds.
        """
        if self.node.immobile:
            return None  # it cannot make way: the other goes round it or gives up
        going = self.node.navigator.goal is not None and not self.node.idle
        patient = self.held is not None and now - self.since >= PATIENCE
        for mate in self.mates.values():
            if mate.waiting_for != self.node.id or not mate.still(now) or mate.lost:
                continue
            if self.held == "wait" and self.waiting_for == mate.id:  # each waits for the other:
                if self.rank > mate.rank:  # the one without the right of way makes way
                    return mate.id
            elif mate.rank < self.rank or not going or patient:
                return mate.id
        return None

    def _way(self, mate: Mate) -> np.ndarray:
        """Where ``mate`` waits to go (its route), or else where it drives next (ahead)."""
        return np.vstack([mate.pose, mate.route if len(mate.route) else mate.ahead])

    def _blocks(self, mate: Mate) -> bool:
        """Whether this robot stands within ``keep`` of ``mate``'s way."""
        here, step = np.array([self.node.pose[:2]]), self.node.navigator.site.terrain.resolution
        return bool(nearest(here, densify(self._way(mate), step))[0] < self.keep(mate))

    def _try_on(self, now: float) -> None:
        """A stopped robot: step aside if asked, else go on if the way is clear."""
        node, nav = self.node, self.node.navigator
        if now - self.since >= DEADLOCK and not self.reported:
            self.reported = True
            node.emit("deadlock", teammate=self.waiting_for, waited=now - self.since)
        if nav.trajectory is None or now < nav.trajectory.t_end:
            return  # still coming to rest
        asker = self._asked(now)
        if self.held == "aside" and self.waiting_for in self.mates:
            mate = self.mates[self.waiting_for]
            if mate.waiting_for == node.id and not mate.lost:
                if self.stuck or self._blocks(mate):  # boxed in, or its new way comes here
                    self._step_aside(now, mate.id, idle=False)
                return  # it still waits: stay out of its way
        elif asker is not None and self.held != "aside":
            self._step_aside(now, asker, idle=False)
            return
        if self.idle_aside:
            self._go_on("made way")
            return
        if self.held == "wait" and not self.mates[self.waiting_for or ""].still(now):
            if not self._gone_by(self.mates[self.waiting_for or ""], now):
                return  # the one it waits for is making way: let it settle first
        awaited = self.mates.get(self.waiting_for or "")
        if self.held == "wait" and awaited is not None and (awaited.immobile or awaited.lost):
            if now - self.since >= PATIENCE:  # it will not make way: the goal is out of reach
                why = "is lost" if awaited.lost else "cannot move"
                node.give_up(f"the way is blocked by {self.waiting_for}, which {why}")
                self._go_on("gave up")
                return
        if self.held == "passage" and self._stretch is not None:
            mates, here = list(self.mates.values()), self._here()
            if (
                keeper := self.passage.against(self._stretch, mates, here, self.rank, now)
            ) is not None:
                self.waiting_for = keeper.id
                return  # still kept: wait on at its mouth
        base = nav.site
        nav.update_map(self._team_site(now), now)
        ok = nav.resume(node.pose, now, lambda traj: self._clear(traj, now, base))
        nav.update_map(base, now)
        if ok:
            self._go_on("way clear")
        elif self.held != "wait" and (blocker := self._blocker(now)) is not None:
            self._held(now, "wait", blocker)  # no way past a still teammate: ask it to make way
        self._mine = nav.trajectory

    def _gone_by(self, mate: Mate, now: float) -> bool:
        """Whether ``mate``, on the move, is already well clear of the way this robot waits on.

        A teammate driving off on a long leg never settles near here: wait no longer.
        """
        way = np.vstack([self.node.pose[:2], self.route])
        return bool(nearest(way, mate.body(now)).min() > 2.0 * self.keep(mate))

    def _blocker(self, now: float) -> str | None:
        """The still teammate nearest the way this robot wants to take, if it stands in it."""
        way = np.vstack([self.node.pose[:2], self.route])
        near = [
            (float(nearest(way, mate.body(now)).min()) - self.keep(mate), mate.id)
            for mate in self.mates.values()
            if mate.still(now)
        ]
        best = min(near, default=None)
        return best[1] if best is not None and best[0] < 0.0 else None

    def _step_aside(self, now: float, asker: str, idle: bool) -> None:
        """Drive to the nearest cell out of ``asker``'s route and rest there."""
        node, nav = self.node, self.node.navigator
        mate = self.mates[asker]
        site = self._team_site(now, touching=True)  # bodies not to be driven through
        t = site.terrain
        way = band(t, self._way(mate), self.keep(mate))
        blocked = site.forbidden
        start = t.world_to_cell(*node.pose[:2], clip=True)
        roomy = self._team_site(now).forbidden  # out of everyone's way, if it can be had
        cell = refuge(~blocked, ~(roomy | way), start) or refuge(~blocked, ~(blocked | way), start)
        if cell == start:
            return  # out of its way already
        self.stuck = cell is None  # boxed in: it tries again at the next retry
        if cell is None:
            if not idle:
                self._held(now, "aside", asker)
            return
        x, y = t.cell_to_world(*cell)
        base = nav.site
        nav.update_map(dataclasses.replace(site, forbidden=blocked), now)
        moved = nav.detour(node.pose, (float(x), float(y)), now)
        nav.update_map(base, now)
        self._held(now, "aside", asker)
        self.idle_aside = idle and moved
        node.emit("step_aside", teammate=asker, to=[float(x), float(y)])

    @property
    def driving(self) -> bool:
        """Whether the node must track PP itself (stepping aside with no task)."""
        nav = self.node.navigator
        return (
            self.idle_aside and nav.trajectory is not None and self.node.time < nav.trajectory.t_end
        )
