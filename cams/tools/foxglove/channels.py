"""CAMS bus messages as Foxglove channels: one writer behind the live server and the MCAP export.

Channels (every timestamp and log time is simulated time):

| topic | schema | one message per |
| --- | --- | --- |
| ``/terrain`` | ``foxglove.Grid`` (``elevation``, float32) | start (and when a viewer subscribes) |
| ``/site`` | ``foxglove.SceneUpdate`` | start, and each ``map/obstacles`` (found cells) |
| ``/tf`` | ``foxglove.FrameTransform`` ``world`` → ``<robot>`` | robot state |
| ``/robots`` | ``foxglove.SceneUpdate`` | plan, stop/startup event, or a second of driving |
| ``/events`` | ``foxglove.Log`` | robot event and control command |
| ``/motion/<robot>`` | ``cams.Motion`` (JSON) | robot state |
| ``/alliance/<robot>/<task>`` | ``cams.Motivation`` (JSON) | activity broadcast |
| ``/tasks/<task>`` | ``cams.TaskProgress`` (JSON) | progress message of that task |
| ``/tasks`` | ``cams.TaskTable`` (JSON) | progress message, and a task's state changed |

``/robots`` holds per robot ``<robot>/model`` (a box locked to its frame),
``<robot>/track`` (the driven track), ``<robot>/plan`` (the current planned
trajectory) and ``<robot>/stops`` (stop points red, startup points green). A ``/tasks``
row has each task's ``state`` (queued ... failed) and ``priority``, kept by mission
control's own ledger from the same messages (tasks added at run time get a row).
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Any

import foxglove
import numpy as np
from foxglove.channels import FrameTransformChannel, GridChannel, LogChannel, SceneUpdateChannel
from foxglove.messages import (
    Color,
    CubePrimitive,
    FrameTransform,
    Log,
    LogLevel,
    Pose,
    SceneEntity,
    SceneUpdate,
    SpherePrimitive,
    Vector3,
)

from cams.config.mission import Mission, TaskSpec
from cams.motion.control import error_posture
from cams.motion.trajectory import Trajectory, TrajectoryError
from cams.net.messages import Activity, Control, Event, Message, Obstacles, Plan, Progress, State
from cams.runtime.ledger import TaskLedger
from cams.runtime.orders import follow
from cams.team.alliance import Alliance
from cams.tools.foxglove.site import (
    WORLD,
    ground,
    line_strip,
    nanoseconds,
    site_update,
    stamp,
    terrain_grid,
    world_entity,
    yaw,
)
from cams.tools.run import plan_trajectory
from cams.world.terrain import terrain_from_mission

TRACK_STEP = 0.05  # m between kept points of a driven track
TRACK_PERIOD = 1.0  # simulated s between track updates of one robot (every state: too much)
PLAN_SAMPLES = 200  # points of a drawn planned trajectory
GREEN = Color(r=0.1, g=0.8, b=0.2, a=1.0)
STOP_RED = Color(r=0.9, g=0.1, b=0.1, a=1.0)
PALETTE = [(0.12, 0.47, 0.71), (1.0, 0.5, 0.05), (0.17, 0.63, 0.17), (0.84, 0.15, 0.16)]
WARNINGS = ("fault", "unreachable", "give_up", "yield", "takeover", "obstacle_seen", "collision")


def _schema(name: str, properties: dict[str, Any]) -> foxglove.Schema:
    body = {"title": name, "type": "object", "properties": properties}
    return foxglove.Schema(name=name, encoding="jsonschema", data=json.dumps(body).encode())


NUMBER, STRING, BOOL = {"type": "number"}, {"type": "string"}, {"type": "boolean"}
OPTIONAL_NUMBER = {"type": ["number", "null"]}
MOTION = _schema(
    "cams.Motion",
    {
        "t": NUMBER,
        "v": NUMBER,
        "omega": NUMBER,
        "v_ref": OPTIONAL_NUMBER,
        "x_e": OPTIONAL_NUMBER,
        "y_e": OPTIONAL_NUMBER,
        "theta_e": OPTIONAL_NUMBER,
        "clearance": OPTIONAL_NUMBER,
        "distance": NUMBER,
        "energy": NUMBER,
    },
)
MOTIVATION = _schema(
    "cams.Motivation", {"t": NUMBER, "value": NUMBER, "theta": NUMBER, "active": BOOL}
)
PROGRESS = _schema(
    "cams.TaskProgress", {"t": NUMBER, "progress": NUMBER, "robot": STRING, "done": BOOL}
)
TABLE = _schema("cams.TaskTable", {"t": NUMBER, "tasks": {"type": "array"}})


@dataclass
class _Robot:
    """What the writer remembers of one robot between messages."""

    color: Color
    faint: Color  # its planned trajectory
    height: float  # m, of its model box
    size: float  # m, footprint diameter
    track: list[tuple[float, float]] = field(default_factory=list)
    plan: Trajectory | None = None
    stops: list[tuple[float, float]] = field(default_factory=list)
    startups: list[tuple[float, float]] = field(default_factory=list)
    newest: State | None = None  # not yet published (live: poses are thinned)
    drawn_at: float = -math.inf  # simulated time its /robots entities were last sent
    changed: bool = False  # its /robots entities differ from the last ones sent


class SceneWriter:
    """Logs a mission's messages to Foxglove channels of one :class:`foxglove.Context`.

    Args:
        mission: the mission (terrain, zones, tasks, robots, ALLIANCE θ).
        context: the context whose sinks (a WebSocket server, an MCAP file) get the messages.
        every_state: publish a pose per state (export); if False, :meth:`flush` publishes
            only each robot's newest (live, where a viewer needs no more than it can draw).
    """

    def __init__(self, mission: Mission, context: foxglove.Context, *, every_state: bool = True):
        self.mission = mission
        self.every_state = every_state
        self.terrain = terrain_from_mission(mission)
        self.theta = {  # robot → behaviour set (task id) → θ, as its engine has them
            r.id: {j: p.theta for j, p in Alliance.from_mission(mission, r.id).sets.items()}
            for r in mission.robots
        }
        self.found: set[tuple[int, int]] = set()
        self.t = 0.0  # newest simulated time seen
        self.ledger = TaskLedger(mission)  # each task's state, by mission control's rules
        self.tasks: dict[str, dict[str, Any]] = {}
        self._rows(mission.tasks)
        self.robots: dict[str, _Robot] = {}
        for i, r in enumerate(mission.robots):
            model = mission.model_of(r.id)
            rgb = PALETTE[i % len(PALETTE)]
            size = 2 * model.geometry.footprint_radius
            self.robots[r.id] = _Robot(
                Color(r=rgb[0], g=rgb[1], b=rgb[2], a=1.0),
                Color(r=rgb[0], g=rgb[1], b=rgb[2], a=0.5),
                size / 2,
                size,
            )
        c = context
        self._grid = GridChannel("/terrain", context=c)
        self._site = SceneUpdateChannel("/site", context=c)
        self._tf = FrameTransformChannel("/tf", context=c)
        self._scene = SceneUpdateChannel("/robots", context=c)
        self._log = LogChannel("/events", context=c)
        self._json: dict[str, foxglove.Channel] = {}
        self._context = c
        for r in mission.robots:
            self._channel(f"/motion/{r.id}", MOTION)
            for task in self.theta[r.id]:
                self._channel(f"/alliance/{r.id}/{task}", MOTIVATION)
        for t in mission.tasks:
            self._channel(f"/tasks/{t.id}", PROGRESS)
        self._channel("/tasks", TABLE)

    def _rows(self, tasks: Iterable[TaskSpec]) -> None:
        """A row of the ``/tasks`` table for each task (those added at run time too)."""
        for t in tasks:
            self.tasks[t.id] = {
                "id": t.id,
                "behavior": t.behavior,
                "progress": 0.0,
                "robot": None,
                "done": False,
                "state": self.ledger.state(t.id),
                "priority": t.priority,
            }

    def _states(self, t: float) -> None:
        """Each row's state and priority by the ledger; the table logged when one changed."""
        self.ledger.now = max(self.ledger.now, t)
        changed = False
        for tid, row in self.tasks.items():
            state, priority = self.ledger.state(tid), self.ledger.priority[tid]
            if (row["state"], row["priority"]) != (state, priority):
                row["state"], row["priority"], changed = state, priority, True
        if changed:
            self._json_log("/tasks", t, {"t": t, "tasks": list(self.tasks.values())})

    def _channel(self, topic: str, schema: foxglove.Schema) -> foxglove.Channel:
        ch = foxglove.Channel(topic, schema=schema, message_encoding="json", context=self._context)
        self._json[topic] = ch
        return ch

    def _json_log(self, topic: str, t: float, body: dict[str, Any]) -> None:
        ch = self._json.get(topic)
        if ch is not None:  # a robot or task the mission does not name is not drawn
            ch.log(body, log_time=nanoseconds(t))

    # ------------------------------------------------------------ static
    def static(self, t: float = 0.0) -> None:
        """Log the terrain and the site (at start, and again for a viewer that joins late)."""
        self._grid.log(terrain_grid(self.terrain, t), log_time=nanoseconds(t))
        self._site.log(
            site_update(self.mission, self.terrain, self.found, t), log_time=nanoseconds(t)
        )

    # ------------------------------------------------------------ messages
    def feed(self, msg: Message, ident: str | None = None) -> None:
        """Take one decoded bus message (``ident``: the key's last chunk, for control)."""
        if isinstance(msg, State):
            self._state(msg)
            self.ledger.held(msg)
            self._states(msg.t)
        elif isinstance(msg, Activity):
            self.ledger.take(msg)
            self._activity(msg)
        elif isinstance(msg, Plan):
            self._plan(msg)
        elif isinstance(msg, Event):
            self._event(msg)
        elif isinstance(msg, Progress):
            self.ledger.take(msg)
            self._progress(msg)
        elif isinstance(msg, Obstacles):
            self._obstacles(msg)
        elif isinstance(msg, Control) and ident != "beat":  # a heartbeat is no command
            text = f"control {ident or '?'}: {msg.reason}" if msg.reason else f"control {ident}"
            self._log_line(msg.t, LogLevel.Info, msg.sender, text)
            known = len(self.mission.tasks)
            self.mission = follow(self.ledger, self.mission, ident, msg)  # cancel, add, ...
            for t in self.mission.tasks[known:]:  # added: a channel and a row each
                self._channel(f"/tasks/{t.id}", PROGRESS)
            self._rows(self.mission.tasks[known:])
            self._states(max(self.t, msg.t))

    def flush(self, *, final: bool = False) -> None:
        """Publish each robot's newest unpublished pose, and its entities if they changed.

        A track is redrawn at most every ``TRACK_PERIOD`` simulated seconds unless
        ``final`` (the end of the run): a long track is thousands of points.
        """
        for rid, r in self.robots.items():
            if r.newest is not None:
                self._pose(r.newest)
                r.newest = None
            if r.changed and (final or self.t >= r.drawn_at + TRACK_PERIOD):
                self._draw(rid, self.t)

    def _state(self, s: State) -> None:
        r = self.robots.get(s.robot)
        if r is None:
            return
        self.t = max(self.t, s.t)
        x, y = s.pose[0], s.pose[1]
        if not r.track or math.hypot(x - r.track[-1][0], y - r.track[-1][1]) >= TRACK_STEP:
            r.track.append((x, y))
            r.changed = True
        if not self.every_state:
            r.newest = s
            return
        self._pose(s)
        if r.changed and s.t >= r.drawn_at + TRACK_PERIOD:
            self._draw(s.robot, s.t)

    def _pose(self, s: State) -> None:
        """The robot's frame transform and its motion sample (speed, tracking error)."""
        x, y, theta = s.pose
        z = ground(self.terrain, x, y)
        self._tf.log(
            FrameTransform(
                timestamp=stamp(s.t),
                parent_frame_id=WORLD,
                child_frame_id=s.robot,
                translation=Vector3(x=x, y=y, z=z),
                rotation=yaw(theta),
            ),
            log_time=nanoseconds(s.t),
        )
        body: dict[str, Any] = {
            "t": s.t,
            "v": s.v,
            "omega": s.omega,
            "v_ref": None,
            "x_e": None,
            "y_e": None,
            "theta_e": None,
            "clearance": s.clearance,
            "distance": s.distance,
            "energy": s.energy,
        }
        plan = self.robots[s.robot].plan
        if plan is not None and plan.t_start <= s.t <= plan.t_end:
            xr, yr, thr, vr, _ = plan.sample(s.t)
            body["x_e"], body["y_e"], body["theta_e"] = error_posture((xr, yr, thr), tuple(s.pose))
            body["v_ref"] = vr
        self._json_log(f"/motion/{s.robot}", s.t, body)

    def _activity(self, a: Activity) -> None:
        self.t = max(self.t, a.t)
        thetas = self.theta.get(a.robot, {})
        for task, value in a.motivation.items():
            body = {
                "t": a.t,
                "value": value,
                "theta": thetas.get(task, 0.0),
                "active": task == a.task,
            }
            self._json_log(f"/alliance/{a.robot}/{task}", a.t, body)

    def _plan(self, p: Plan) -> None:
        r = self.robots.get(p.robot)
        if r is None:
            return
        self.t = max(self.t, p.t)
        try:
            r.plan = plan_trajectory(p)
        except (TrajectoryError, KeyError, TypeError, ValueError):
            r.plan = None  # a table that is no trajectory draws nothing (the recorder keeps it)
        r.changed = True
        self._draw(p.robot, p.t)

    def _event(self, e: Event) -> None:
        self.t = max(self.t, e.t)
        level = LogLevel.Warning if e.event in WARNINGS else LogLevel.Info
        task = f" [{e.task}]" if e.task else ""
        detail = json.dumps(e.detail, default=str, separators=(",", ":"))
        self._log_line(e.t, level, e.robot, f"{e.event}{task} {detail}")
        r = self.robots.get(e.robot)
        at = e.detail.get("at")
        if r is None or not _is_point(at):
            return
        if e.event in ("stop_inserted", "startup"):
            (r.stops if e.event == "stop_inserted" else r.startups).append((at[0], at[1]))
            r.changed = True
            self._draw(e.robot, e.t)

    def _log_line(self, t: float, level: LogLevel, name: str, text: str) -> None:
        self._log.log(
            Log(timestamp=stamp(t), level=level, message=text, name=name),
            log_time=nanoseconds(t),
        )

    def _progress(self, p: Progress) -> None:
        self.t = max(self.t, p.t)
        row = self.tasks.get(p.task)
        if row is None:
            return
        row.update(progress=p.progress, robot=p.robot, done=bool(row["done"]) or p.done)
        body = {"t": p.t, "progress": p.progress, "robot": p.robot, "done": p.done}
        self._json_log(f"/tasks/{p.task}", p.t, body)
        self._json_log("/tasks", p.t, {"t": p.t, "tasks": list(self.tasks.values())})

    def _obstacles(self, o: Obstacles) -> None:
        self.t = max(self.t, o.t)
        rows, cols = self.terrain.shape
        self.found.update(
            (int(c[0]), int(c[1]))
            for c in o.cells
            if len(c) == 2 and 0 <= c[0] < rows and 0 <= c[1] < cols
        )
        self._site.log(
            site_update(self.mission, self.terrain, self.found, o.t), log_time=nanoseconds(o.t)
        )

    # ------------------------------------------------------------ robots
    def _draw(self, rid: str, t: float) -> None:
        """Send one robot's entities: model, driven track, planned trajectory, stops."""
        r = self.robots[rid]
        r.drawn_at, r.changed = t, False
        ts = stamp(t)
        model = SceneEntity(
            timestamp=ts,
            frame_id=rid,
            id=f"{rid}/model",
            frame_locked=True,
            cubes=[
                CubePrimitive(
                    pose=Pose(position=Vector3(x=0.0, y=0.0, z=r.height / 2), orientation=yaw(0)),
                    size=Vector3(x=r.size, y=0.7 * r.size, z=r.height),
                    color=r.color,
                )
            ],
        )
        entities = [model]
        if len(r.track) > 1:
            track = line_strip(self.terrain, np.array(r.track), r.color, 3.0)
            entities.append(world_entity(ts, f"{rid}/track", lines=[track]))
        if r.plan is not None:
            q = r.plan.samples(np.linspace(r.plan.t_start, r.plan.t_end, PLAN_SAMPLES))[:, :2]
            line = line_strip(self.terrain, q, r.faint, 1.5)
            entities.append(world_entity(ts, f"{rid}/plan", lines=[line]))
        spheres = [self._sphere(p, STOP_RED) for p in r.stops]
        spheres += [self._sphere(p, GREEN) for p in r.startups]
        if spheres:
            entities.append(world_entity(ts, f"{rid}/stops", spheres=spheres))
        self._scene.log(SceneUpdate(entities=entities), log_time=nanoseconds(t))

    def _sphere(self, xy: tuple[float, float], color: Color) -> SpherePrimitive:
        z = ground(self.terrain, xy[0], xy[1]) + 0.3
        return SpherePrimitive(
            pose=Pose(position=Vector3(x=xy[0], y=xy[1], z=z), orientation=yaw(0)),
            size=Vector3(x=0.4, y=0.4, z=0.4),
            color=color,
        )


def _is_point(value: Any) -> bool:
    """Whether an event detail is an [x, y] of finite numbers (details are free-form)."""
    return (
        isinstance(value, list | tuple)
        and len(value) >= 2
        and all(isinstance(v, int | float) and math.isfinite(v) for v in value[:2])
    )
