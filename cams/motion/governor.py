"""The reference governor: PP's safety layer between the trajectory and the tracking law.

PP's reference q_r(t) is timed for a body that obeys the robot file's limits.
A body that cannot keep up — a slowed or stalled drive (``cams run --fault
ROBOT@S:slow:F``, ``stall``) — falls behind a reference that keeps its
schedule (with wheels at 30 % the quickstart's scout1 ended 4–10 m behind it),
and the law, pulled towards a point metres ahead, drives the chord to it and
cuts the path's corners into forbidden space. The
:class:`Navigator <cams.motion.navigation.Navigator>` runs every control step
through a :class:`Governor`, which keeps the body on the path's geometry:

* **hold** — the reference runs on its own clock τ ≤ t. Two errors are held:
  the reference's lead on the body along its own heading and, in a turn in
  place, how far it has turned past the body (a body ahead is never waited for).
  Up to :data:`HOLD_START` of its margin τ advances with t; beyond, it slows
  linearly and at the margin it stands. The lead's margin is ``margin`` = half of
  min(ε, τ) (the planner's ``[planner] epsilon, tau``), less as a rest comes near
  (the reference's braking distance, down to ``floor``), so the body also reaches
  corners and goals; the heading's is :data:`HEADING_MARGIN`, down to
  :data:`HEADING_FLOOR` as a turn in place ends. The feedforward (v_r, ω_r) stays
  the reference's at τ, so the law keeps driving towards it: the body follows the
  path at the speed it can, the reference at most ``margin`` ahead, and a
  uniformly slowed drive keeps the curvature it is asked for. Short of a rest at
  the goal the reference waits (:data:`ARRIVAL_HOLD` s before it, still moving)
  until the body is within the goal tolerance. A fault-free robot tracks to a
  few centimetres and never reaches these margins: its reference is today's,
  sample for sample.
* **re-time** — the lag t − τ is written into the trajectory in place
  (:func:`delay`: its table shifted later, the geometry untouched, so the
  reference stays continuous) once :data:`RETIME` s have gathered, before its
  schedule would end while τ has not, and before :meth:`Navigator.update_map` or
  :meth:`Navigator.stop` cut it (:meth:`Governor.settle`). Every reader of
  ``navigator.trajectory`` — the goal checker, traffic's look-ahead and its
  stepping aside, which drive until ``t_end`` — sees the reference in mission
  time to within :data:`RETIME`, and holds the same object: a re-timing is no
  new plan to broadcast.
* **stall** — held for :data:`STALL_TIME` s and :data:`STALL_TRAVEL` m of
  commanded wheel travel while the body covers less than :data:`STALL_SHARE` of
  it (wheels at 0), or :data:`LOST` margins from a held reference (drifting), or
  held :data:`STUCK_TIME` s where the law has too little feedforward to move it
  (stuck: a trajectory that starts far from the body): the reference stops at the
  measured pose (a rest: the command ramps down at the limits, and the plan says
  the robot stands). After a drift or when stuck PP replans from the pose at
  once; after a stall the robot probes its wheels by turning in place
  (:data:`PROBE_SPIN`, :data:`PROBE_TIME`), after a wait that doubles from
  ``PROBE[0]`` to ``PROBE[1]`` s, and once they turn PP replans from where it is
  (:meth:`Navigator.replan_from`, by way of its cell's centre).
* **brake** — the command (v, ω) is projected from the measured pose along its
  arc over the body's stopping distance (its measured speed, braking at a_max on
  the command) plus :data:`BRAKE_LEAD` s of travel; if that enters forbidden space
  of the robot's map — a forbidden sample's disc, as
  :class:`cams.world.site.Clearance` measures it — while the robot is not in it,
  v and ω ramp down at a_max and γ_max instead, the reference is held, and once
  the robot stands PP replans from where it is.

Interventions are counted (``holds``, ``retimes``, ``stalls``, ``probes``,
``brakes``); stops, probes, replans and brakes are also queued as events
(:meth:`Governor.pop_events`).
"""

from __future__ import annotations

import dataclasses
import math
from bisect import bisect_right
from collections import deque
from typing import Any, Protocol

import numpy as np
from scipy import ndimage

from cams.config.mission import PlannerSpec
from cams.config.robot_model import RobotModel
from cams.motion.control import TrackingController
from cams.motion.segments import LINE, Segment, same_point
from cams.motion.trajectory import Trajectory
from cams.world.kinematics import Pose
from cams.world.site import SiteMaps

MARGIN_SHARE = 0.5  # the hold margin is this share of min(epsilon, tau)
MIN_MARGIN = 0.1  # m: the least margin (planner margins near zero) and lead near a rest
RETIME = 0.5  # s of lag gathered before the trajectory is re-timed
STALL_TIME = 2.0  # s a held reference waits before judging the body stalled
STALL_SHARE = 0.02  # a body that covers less than this share of its command is stalled
STALL_TRAVEL = 2.0  # m of commanded travel (wheel arc) before a stall can be judged
HEADING_MARGIN = 0.3  # rad: the heading error at which the reference stands
HEADING_FLOOR = 0.12  # rad: the heading error allowed as a turn in place ends
HOLD_START = 0.6  # the reference slows from this share of an error's margin, stands at 1
STUCK_TIME = 5.0  # s held with the body all but still and hardly commanded: stuck
STUCK_MOVE = 0.05  # m (and wheel arc of its turning) that a held body must make in that time
LOST = 2.0  # a body this many margins from a held reference drifts away from it
PROBE = (2.0, 16.0)  # s: first and longest wait before a stopped robot replans
PROBE_SPIN = 0.5  # share of omega_max a stalled robot turns in place at to probe its wheels
PROBE_TIME = 2.0  # s a probe turns before it judges the wheels still stalled
ARRIVAL_HOLD = 0.25  # s short of a rest at the goal that the reference waits for the body
SPEED_SAMPLES = 25  # measured positions the brake's speed estimate spans (0.5 s at 50 Hz)
EVENTS = 64  # interventions kept for pop_events
BRAKE_LEAD = 0.05  # s of travel at the commanded speed added to the stopping distance


def _ramp(error: float, margin: float) -> float:
    """The reference's rate for an error: 1 up to HOLD_START × margin, then linearly to 0."""
    return min(1.0, max(0.0, (margin - error) / ((1.0 - HOLD_START) * margin)))


def _rests(traj: Trajectory) -> list[tuple[float, float, float]]:
    """(t, x, y) of each row after the start where the reference comes to rest, in time order."""
    return [(r.t, r.x, r.y) for r in traj.table[1:] if r.v == 0.0 and r.omega == 0.0]


def delay(traj: Trajectory, lag: float) -> None:
    """Move ``traj``'s schedule ``lag`` seconds later, in place; the geometry is untouched.

    In place, not a new trajectory: whoever holds the object (traffic's hold and
    step-aside state, the node's last plan, a behaviour) keeps it and sees the new
    timing, and a re-timing is no new plan to broadcast (teammates get the
    reference from each activity's look-ahead).
    """
    rows = tuple(dataclasses.replace(r, t=r.t + lag) for r in traj.table)
    traj._rows, traj._t1 = rows, [r.t for r in rows[1:]]  # what Trajectory.sample reads


def at_rest(pose: Pose, t: float) -> Trajectory:
    """A reference standing at ``pose`` from time t (the start row alone)."""
    x, y, theta = (float(c) for c in pose)
    return Trajectory([Segment(0, LINE, "start", (0.0, 0.0, 0.0, 0.0), x, y, theta, 0.0, 0.0, t)])


class Navigator(Protocol):
    """What the governor uses of its :class:`cams.motion.navigation.Navigator`."""

    trajectory: Trajectory | None
    goal: tuple[float, ...] | None
    site: SiteMaps
    controller: TrackingController

    def replan_from(self, pose: Pose, t: float) -> None:
        """PP from rest at ``pose`` to the goal."""


class Governor:
    """The reference clock and the brake of one navigator (module docstring).

    Args:
        model: the robot (limits for the brake, track width for the stall test).
        planner: the mission's ``[planner]`` table; its ε and τ set the margin.
    """

    def __init__(self, model: RobotModel, planner: PlannerSpec):
        """Start with no trajectory governed and nothing held."""
        self.model = model
        self.margin = max(MIN_MARGIN, MARGIN_SHARE * min(planner.epsilon, planner.tau))
        self.floor = min(self.margin, max(MIN_MARGIN, model.tracking.goal_tolerance.xy))
        self._a, self._gamma = model.limits.a_max, model.limits.gamma_max
        self.lag = 0.0  # s the reference runs behind the governed trajectory's schedule
        self.holds = self.retimes = self.stalls = self.brakes = self.probes = 0
        self._traj: Trajectory | None = None  # the trajectory whose clock this is
        self._rests: list[tuple[float, float, float]] = []  # its rests after the start: t, x, y
        self._holding = False
        self._window: tuple[float, Pose, float] | None = None  # since when held, pose, travel
        self._rest: Trajectory | None = None  # the rest it stopped the reference at
        self._stalled_at = False  # that rest is a stall's: probe the wheels before replanning
        self._retry = 0.0  # when a stopped robot probes or replans
        self._probe: tuple[float, float, float] | None = None  # since when, heading, travel
        self._moved = False  # the probe saw the wheels turn
        self._wait = PROBE[0]
        self._last_stop = -math.inf
        self._braking = False
        self._events: deque[tuple[str, dict[str, Any]]] = deque(maxlen=EVENTS)
        self._track: deque[tuple[float, float, float]] = deque(maxlen=SPEED_SAMPLES)
        self._sampled: tuple[Trajectory | None, float, Any] = (None, 0.0, None)
        self._clear: tuple[object, np.ndarray] | None = None  # a site's forbidden mask, its EDT

    @property
    def stalled(self) -> bool:
        """A stall was judged and the wheels have not been seen to turn since."""
        return self._stalled_at and not self._moved

    # -- what the navigator asks, every control step -------------------------------------
    def clock(self, nav: Navigator, t: float, pose: Pose, dt: float) -> float:
        """The reference time for this control step at mission time t; holds, stops, replans."""
        self._track.append((t, pose[0], pose[1]))
        traj = nav.trajectory
        if traj is None:
            return t
        if traj is not self._traj:
            self._adopt(traj)
        if self._rest is not None:
            self._at_rest(nav, t, pose, dt)
            return t
        tau = t - self.lag
        if tau >= traj.t_end:  # at its final rest
            if self.lag > 0.0:
                self._retime()  # the goal checker's settling time counts from here
            return t
        ref = traj.sample(tau)
        self._sampled = (traj, tau, ref)
        off = math.dist(ref[:2], pose[:2])
        rate = 0.0 if self._braking else self._rate(ref, pose)
        cap = self._arrival_hold(nav, tau, pose)
        if cap is not None:
            rate = min(rate, max(0.0, (cap - tau) / dt))
        if rate < 1.0:
            self.lag += (1.0 - rate) * dt
            if not self._holding:
                self.holds += 1
            self._holding = True
            if not self._braking and self._stalled(nav, t, pose, off, dt):
                return t
        else:
            self._holding, self._window = False, None
        if self.lag >= RETIME or (self.lag > 0.0 and t + 2.0 * dt >= traj.t_end):
            self._retime()  # its schedule ends only once the reference rests
        return t - self.lag

    def sample(self, traj: Trajectory, t: float) -> tuple[float, float, float, float, float]:
        """``traj.sample(t)``, reusing the sample :meth:`clock` took when it is the same."""
        cached, at, ref = self._sampled
        return ref if cached is traj and at == t else traj.sample(t)

    def command(
        self,
        nav: Navigator,
        t: float,
        ref: tuple[float, float, float, float, float],
        pose: Pose,
        dt: float,
    ) -> tuple[float, float]:
        """The law's saturated (v, ω) for ``ref``, or a brake if it would enter forbidden space."""
        ctl = nav.controller
        prev = ctl.v, ctl.omega
        v, omega = ctl.command(ref, pose, dt)
        if not self._braking and self._rest is None and self._entering(nav, pose, v, omega, dt):
            self._braking = True
            self.brakes += 1
            self._events.append(("brake", {"at": [pose[0], pose[1]], "v": v, "omega": omega}))
        if self._braking:  # v and ω each down at its own limit: the shortest stop
            v, omega = self._toward(ctl, prev, 0.0, dt)
            if v == 0.0 and omega == 0.0:
                self._braking = False
                self._stop(nav, pose, t, "brake")
        elif self._probe is not None:  # turn in place: the footprint sweeps nothing new
            spin = 0.0 if self._moved else PROBE_SPIN * ctl.limits.omega_max
            v, omega = self._toward(ctl, prev, spin, dt)
        return v, omega

    @staticmethod
    def _toward(
        ctl: TrackingController, prev: tuple[float, float], omega: float, dt: float
    ) -> tuple[float, float]:
        """(v, ω) from ``prev``: v down to 0 at a_max, ω towards ``omega`` at γ_max."""
        lim = ctl.limits
        v = math.copysign(max(0.0, abs(prev[0]) - lim.a_max * dt), prev[0])
        step = max(-lim.gamma_max * dt, min(lim.gamma_max * dt, omega - prev[1]))
        ctl.v, ctl.omega = v, prev[1] + step
        return ctl.v, ctl.omega

    def settle(self, nav: Navigator) -> None:
        """Write the lag into the trajectory now (before a caller acts on it in mission time)."""
        if nav.trajectory is not None and nav.trajectory is self._traj and self.lag > 0.0:
            self._retime()

    def pop_events(self) -> list[tuple[str, dict[str, Any]]]:
        """Stops, probes, replans and brakes since the last call: (kind, fields), oldest first.

        At most :data:`EVENTS` are kept; holds and re-timings are only counted.
        """
        out = list(self._events)
        self._events.clear()
        return out

    # -- inside ------------------------------------------------------------------------
    def _rate(self, ref: tuple[float, float, float, float, float], pose: Pose) -> float:
        """How fast τ advances (0..1) for the reference ``ref`` and the measured pose.

        The errors held are the reference's lead on the body along its own heading
        and, in a turn in place, how far it has turned past the body. The lead
        allowed is ``margin``, less as a rest comes near: the reference's braking
        distance v_r²/(2 a_max), not below ``floor``, so the body reaches each rest
        (a corner turned in place, a goal) within ``floor``; the turn allowed shrinks
        the same way, to :data:`HEADING_FLOOR` as the turn ends, so the body sets off
        on its heading. A body ahead of the reference is never waited for, and at a
        rest (v_r = ω_r = 0) τ goes on: the law cannot move the body towards a
        resting reference.
        """
        vr, wr = ref[3], ref[4]
        if vr == 0.0 and wr == 0.0:
            return 1.0
        off = math.cos(ref[2]) * (ref[0] - pose[0]) + math.sin(ref[2]) * (ref[1] - pose[1])
        if vr != 0.0:
            return _ramp(off, min(self.margin, max(self.floor, vr * vr / (2.0 * self._a))))
        turned = math.remainder(ref[2] - pose[2], math.tau) * math.copysign(1.0, wr)  # ahead: > 0
        heading = min(HEADING_MARGIN, max(HEADING_FLOOR, wr * wr / (2.0 * self._gamma)))
        return min(_ramp(off, self.margin), _ramp(turned, heading))

    def _adopt(self, traj: Trajectory) -> None:
        """A trajectory set by someone else: it runs in mission time, nothing is held."""
        self._traj, self.lag = traj, 0.0
        self._holding, self._window, self._braking = False, None, False
        if traj is not self._rest:
            self._rest, self._stalled_at, self._probe, self._moved = None, False, None, False
        self._rests = _rests(traj)

    def _retime(self) -> None:
        assert self._traj is not None
        delay(self._traj, self.lag)
        self._rests = [(t + self.lag, x, y) for t, x, y in self._rests]
        self.lag = 0.0
        self.retimes += 1

    def _stalled(self, nav: Navigator, t: float, pose: Pose, off: float, dt: float) -> bool:
        """Judge a held reference: stop it if the body does not move, is stuck, or drifts away.

        Stuck: held :data:`STUCK_TIME` s at a reference too slow for the law to move
        the body (a tiny v_r, as a trajectory starts far from the body): PP replans
        from the pose at once, as after a drift.
        """
        if off > LOST * self.margin:
            self._stop(nav, pose, t, "drifting")
            return True
        if self._window is None:
            self._window = (t, pose, 0.0)
            return False
        t0, p0, travel = self._window
        c, half = nav.controller, 0.5 * self.model.geometry.track_width
        travel += (abs(c.v) + half * abs(c.omega)) * dt  # the wheels' commanded arc
        self._window = (t0, p0, travel)
        moved = math.dist(p0[:2], pose[:2]) + half * abs(pose[2] - p0[2])
        if travel < STALL_TRAVEL and t - t0 >= STUCK_TIME and moved < STUCK_MOVE:
            self._stop(nav, pose, t, "stuck")  # a held reference where the law has no gain
            return True
        if t - t0 < STALL_TIME or travel < STALL_TRAVEL:
            return False
        noise = 6.0 * self.model.body.pose_noise * (1.0 + half / self.model.geometry.track_width)
        if moved < STALL_SHARE * travel + noise:
            self._stop(nav, pose, t, "stalled")
            return True
        self._window = (t, pose, 0.0)
        self._wait = PROBE[0]
        return False

    def _stop(self, nav: Navigator, pose: Pose, t: float, why: str) -> None:
        """Stop the reference at the measured pose; PP replans from there after a wait.

        The wait is 0 after a brake or a drift, ``PROBE[0]`` after a stall, and it
        doubles (up to ``PROBE[1]``) while stops follow each other within ``PROBE[1]`` s.
        """
        again = t - self._last_stop < PROBE[1]
        wait = self._backoff(t) if why == "stalled" or again else 0.0
        self._last_stop = t
        if why == "stalled":
            self.stalls += 1
        self._events.append(("reference_stopped", {"reason": why, "at": [pose[0], pose[1]]}))
        rest = at_rest(pose, t)
        nav.trajectory = rest
        self._adopt(rest)
        self._rest, self._stalled_at = rest, why == "stalled"
        self._retry = t + wait

    def _backoff(self, t: float) -> float:
        """The wait before the next try: ``PROBE[0]``, doubling up to ``PROBE[1]``."""
        wait, self._wait = self._wait, min(PROBE[1], 2.0 * self._wait)
        self._last_stop = t
        return wait

    def _at_rest(self, nav: Navigator, t: float, pose: Pose, dt: float) -> None:
        """A stopped reference: replan when due, after a stall once a probe saw the wheels turn.

        The probe turns in place at ``PROBE_SPIN`` × ω_max for up to ``PROBE_TIME`` s;
        the rest stays the plan, so teammates see a robot that stands. Wheels that
        turn end it at once and PP replans from the pose; wheels that do not leave
        the robot stopped, the next probe after a doubled wait.
        """
        ctl = nav.controller
        standing = ctl.v == 0.0 and ctl.omega == 0.0
        if self._probe is not None:
            t0, heading, travel = self._probe
            travel += 0.5 * self.model.geometry.track_width * abs(ctl.omega) * dt
            self._probe = (t0, heading, travel)
            if not self._moved and travel > 0.0:
                half = 0.5 * self.model.geometry.track_width
                noise = 6.0 * self.model.body.pose_noise * half / self.model.geometry.track_width
                self._moved = half * abs(pose[2] - heading) >= STALL_SHARE * travel + noise
            if self._moved and standing:
                self._probe, self._moved = None, False
                self._wait = PROBE[0]
                self._replan(nav, t, pose)
            elif not self._moved and t - t0 >= PROBE_TIME:  # still stalled: wait again
                self._probe = None
                self.probes += 1
                self._events.append(("stall_probed", {"at": [pose[0], pose[1]]}))
                self._retry = t + self._backoff(t)
            return
        if t < self._retry or not standing:
            return
        if self._stalled_at:
            self._probe, self._moved = (t, pose[2], 0.0), False
        else:
            self._replan(nav, t, pose)

    def _replan(self, nav: Navigator, t: float, pose: Pose) -> None:
        """PP from where the robot stands to its goal (or a miss, if no way is left)."""
        self._rest = None
        self._events.append(("replanned_from_pose", {"at": [pose[0], pose[1]]}))
        nav.replan_from(pose, t)

    def _arrival_hold(self, nav: Navigator, tau: float, pose: Pose) -> float | None:
        """The latest τ before the next rest at the goal while the body is not yet there.

        The reference waits :data:`ARRIVAL_HOLD` s short of that rest, still moving, so
        the law brings the body within the goal tolerance (at rest its gain is 0).
        None if there is no such rest ahead, or the body is already within tolerance.
        """
        goal = nav.goal
        if goal is None:
            return None
        i = bisect_right(self._rests, (tau, math.inf, math.inf))
        if i >= len(self._rests):
            return None
        t_rest, x, y = self._rests[i]
        if not same_point((x, y), goal):
            return None
        if math.dist((x, y), pose[:2]) <= self.model.tracking.goal_tolerance.xy:
            return None
        return t_rest - ARRIVAL_HOLD

    def _speed(self) -> float:
        """The body's speed over the last :data:`SPEED_SAMPLES` measured positions (m/s).

        Pose noise adds at most about 2√2 × pose_noise over the span; no estimate
        (fewer than two samples, or none apart in time) is an infinite speed.
        """
        if len(self._track) < 2 or self._track[-1][0] <= self._track[0][0]:
            return math.inf
        (t0, x0, y0), (t1, x1, y1) = self._track[0], self._track[-1]
        noise = 3.0 * self.model.body.pose_noise
        return (math.hypot(x1 - x0, y1 - y0) + noise) / (t1 - t0)

    def _entering(self, nav: Navigator, pose: Pose, v: float, omega: float, dt: float) -> bool:
        """Whether the arc of (v, ω) from ``pose`` over the stopping distance meets forbidden space.

        The body's speed is measured (:meth:`_speed`): a drive that makes only a share
        k of its command also brakes at k·a_max, so it stops within k·v²/(2 a_max).
        Forbidden space as :class:`cams.world.site.Clearance` measures it: the disc of
        radius res/2 around each forbidden sample (a path may pass a forbidden
        cell's corner where the planner cuts a corner between two free cells).
        """
        if v == 0.0:
            return False
        site = nav.site
        mask, res = site.forbidden, site.terrain.resolution
        x0, y0 = site.terrain.origin
        rows, cols = mask.shape
        if self._clear is None or self._clear[0] is not mask:  # off the map counts too
            edt = ndimage.distance_transform_edt(~np.pad(mask, 1, constant_values=True))
            self._clear = (mask, res * edt[1:-1, 1:-1] - 1.21 * res)  # 1.21 > √2/2 + 1/2
        r0, c0 = math.floor((pose[1] - y0) / res + 0.5), math.floor((pose[0] - x0) / res + 0.5)
        inside = 0 <= r0 < rows and 0 <= c0 < cols
        # the stopping distance at the command's speed bounds the body's: far enough, done
        if inside and self._clear[1][r0, c0] > v * v / (2.0 * self._a) + abs(v) * (BRAKE_LEAD + dt):
            return False
        speed = min(abs(v), self._speed())  # what the body makes of the command
        # braking at a_max on the command, the body (at speed/|v| of it) stops in this
        reach = speed * abs(v) / (2.0 * self._a) + speed * (BRAKE_LEAD + dt)
        if reach <= 0.0:
            return False

        def forbidden(x: float, y: float) -> bool:  # in a forbidden sample's disc, or off the map
            fc, fr = (x - x0) / res, (y - y0) / res
            c, r = math.floor(fc + 0.5), math.floor(fr + 0.5)
            if not (0 <= r < rows and 0 <= c < cols):
                return True
            return bool(mask[r, c]) and (fc - c) ** 2 + (fr - r) ** 2 < 0.25

        x, y, th = pose
        if forbidden(x, y):
            return False  # already in a margin: let the law take it out
        kappa = omega / v if v != 0.0 else 0.0
        step = 0.25 * res
        n = max(1, math.ceil(reach / step))
        sign = 1.0 if v >= 0.0 else -1.0
        for i in range(1, n + 1):
            s = sign * reach * i / n
            if abs(kappa * s) < 1e-6:
                px, py = x + s * math.cos(th), y + s * math.sin(th)
            else:
                px = x + (math.sin(th + kappa * s) - math.sin(th)) / kappa
                py = y - (math.cos(th + kappa * s) - math.cos(th)) / kappa
            if forbidden(px, py):
                return True
        return False
