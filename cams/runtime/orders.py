"""The operator's commands to mission control, and its answers on ``control/reply``.

``control/pause``, ``control/resume`` and ``control/abort`` act as they come. The
commands of :data:`ANSWERED` are judged by mission control, which answers each on
``control/reply`` (its own key: the ACL and the sender check let no one else say it):
a Control naming the command's ``task`` and ``ref`` again, whose ``reason`` is
:data:`ACCEPTED` or the refusal in the usual ``key.path: expected, found`` form. A
refused command changes nothing and is counted (``dropped_unauthorized``; one naming a
task or robot the mission does not have: ``dropped_malformed``). A command whose ``ref``
was answered already (a replay) is refused. Commands replayed from a recording
(:mod:`cams.runtime.resume`) are applied again but not answered again.

* ``control/cancel`` goes to the ledger (:meth:`cams.runtime.ledger.TaskLedger.cancel`);
  the robots hear the operator's own message (:mod:`cams.runtime.robot_orders`).
* ``control/add`` (``tasks``: ``[[tasks]]`` tables) is validated as ``cams run``
  validates a mission (:mod:`cams.runtime.dispatch`); accepted, the ledger keeps books
  on the new tasks and control tells the robots on ``control/tasks``.
* ``control/forfeit`` (a task under way, while a teammate that may do it is in the
  team) and ``control/priority`` (a task not ended yet) are told the robots on
  ``control/tasks`` too, once accepted: ``reason`` names the command.
* ``control/finish`` ends an open mission (``[mission] end = "open"``), succeeded.
* ``control/decommission`` (``robot``, ``mode`` reassign or finish) and
  ``control/recommission`` take a robot out of service and back: told on
  ``control/tasks``; the robot acts on it (:meth:`cams.runtime.robot_orders.RobotOrders.service`).
  A task only robots out of service may do is not stranded: the mission waits for
  the operator (a recommission, an end, an abort) or its time limit.
* ``control/close`` (``zone``, ``polygon``: checked as a mission file's zone, every
  corner on the terrain), ``control/limit`` (the same, and ``speed`` in (0, v_max] of
  the fastest model) and ``control/open`` (a zone closed or limited before): told on
  ``control/tasks``; each robot forbids it on its map or caps its speed in it
  (:mod:`cams.runtime.zones`).
"""

from __future__ import annotations

from typing import Any

from cams.config.dispatch import closed_zone, with_tasks
from cams.config.mission import Mission
from cams.config.schema import ValidationError
from cams.net.bus import CONTROL_ID, OPERATOR_ID, Bus, Inbound, Keys
from cams.net.messages import Control, RobotView, TaskView, View
from cams.runtime.dispatch import admit_tasks, said
from cams.runtime.ledger import CANCELED, COMPLETED, FAILED, RobotEntry, TaskLedger
from cams.runtime.sanity import Sense

ACCEPTED = "accepted"  # a reply's reason when the command was taken
#: The commands mission control answers on ``control/reply``.
ANSWERED = ("cancel", "add", "forfeit", "priority", "finish", "decommission", "recommission") + (
    "close",
    "open",
    "limit",
)
TOLD = "tasks"  # the key control tells the robots an accepted add, forfeit or priority on
OPEN = "open"  # [mission] end: the mission runs until the operator's control/finish
REASSIGN, FINISH = "reassign", "finish"  # how a decommissioned robot leaves its task


def follow(ledger: TaskLedger, mission: Mission, ident: str | None, msg: Any) -> Mission:
    """A watcher's ledger (Foxglove) after one recorded command; the mission, tasks added.

    It takes what changed the team's tasks: the operator's cancel (judged again by the
    same rule) and what mission control accepted (``control/tasks``: tasks added,
    priorities); the rest is for the robots.
    """
    if ident == "cancel" and msg.sender == OPERATOR_ID:
        ledger.cancel(msg.task, msg.reason)
    elif ident == TOLD and msg.sender == CONTROL_ID and msg.reason == "add" and msg.tasks:
        try:
            mission, ids = with_tasks(mission, msg.tasks, TOLD)
        except ValidationError:  # control accepted it: another mission file than control's
            return mission
        ledger.add(t for t in mission.tasks if t.id in ids)
    elif ident == TOLD and msg.sender == CONTROL_ID and msg.reason == "priority":
        if msg.task in ledger.priority and msg.priority is not None:
            ledger.priority[msg.task] = msg.priority
    return mission


class Orders:
    """The operator's part of :class:`cams.runtime.mission_control.MissionControl`."""

    bus: Bus
    keys: Keys
    mission: Mission
    ledger: TaskLedger
    sense: Sense
    robots: dict[str, RobotEntry]
    paused: bool
    aborted: str | None
    finished: str | None
    going: bool
    t: float
    told: list[Control]  # every control/tasks said, in order (an admission carries them)
    zones: dict[str, Any]  # zone id -> its polygon: the zones closed at run time
    answered: set[str]  # refs of the commands answered

    def _obey(self, inbound: Inbound) -> None:
        """Act on one of the operator's commands (any sender's but control's own)."""
        msg: Any = inbound.message
        if inbound.ident == "pause":
            self.paused = True
        elif inbound.ident == "resume":
            self.paused = False
        elif inbound.ident == "abort":
            self.aborted = msg.reason or f"aborted by {msg.sender}"
        elif inbound.ident in ANSWERED:
            self.answer(inbound, self._judge(inbound.ident, msg))

    def answer(self, inbound: Inbound, why: str | None) -> None:
        """Say whether a command was taken (``why`` None) or why not, on ``control/reply``."""
        msg: Any = inbound.message
        if why:
            self.bus.refuse(inbound.key, why)
        if msg.ref is not None:
            self.answered.add(msg.ref)
        if self.going:  # live, not replayed from a recording
            answer = Control(
                sender=CONTROL_ID, t=self.t, reason=why or ACCEPTED, task=msg.task, ref=msg.ref
            )
            self.bus.put(self.keys.control("reply"), answer)

    def _judge(self, command: str, msg: Control) -> str | None:
        """Carry out ``command``; why it was refused, or None."""
        if msg.ref is not None and msg.ref in self.answered:
            return f"control/{command}: ref {msg.ref!r} was answered already (a replay)"
        if command == "cancel":
            if (why := self.ledger.cancel(msg.task, msg.reason)) is None:
                self._tell("cancel", task=msg.task)  # the robots heard it: for a restart
            return why
        if command == "add":
            return self._add(msg.tasks or "")
        if command == "finish":
            end = self.mission.file.mission.end
            if end != OPEN:
                return f'control/finish: mission.end: expected "open", found "{end}" (cams abort)'
            self.finished = msg.reason or "ended by the operator"
            return None
        if command in ("decommission", "recommission"):
            return self._service(command, msg.robot, msg.mode)
        if command in ("close", "open", "limit"):
            return self._zone(command, msg.zone, msg.polygon, msg.speed)
        why, holder = self._task_order(command, msg)
        if why is None:
            self._tell(command, task=msg.task, priority=msg.priority, robot=holder)
        return why

    def _add(self, text: str) -> str | None:
        """Add the tasks of ``text``, validated; why not, or None."""
        if not text:
            return "control/add: tasks: expected [[tasks]] tables (TOML), found nothing"
        try:
            self.mission, ids = admit_tasks(self.mission, text)
        except ValidationError as exc:
            return said(exc.problems)
        self.ledger.add(t for t in self.mission.tasks if t.id in ids)
        self.sense.tasks = frozenset(t.id for t in self.mission.tasks)
        self._tell("add", tasks=text)
        return None

    def _service(self, command: str, rid: str | None, mode: str | None) -> str | None:
        """Take a robot out of service or back into it; why not, or None."""
        robot = self.robots.get(rid or "")
        if robot is None:
            return f"control/{command}: robot: expected a robot of the mission, found {rid!r}"
        mode = (mode or REASSIGN) if command == "decommission" else None
        if mode not in (REASSIGN, FINISH, None):
            return f"control/decommission: mode: expected {REASSIGN} or {FINISH}, found {mode!r}"
        if (mode is None) == (robot.retired is None):
            said = "in service" if mode is None else f"out of service ({robot.retired})"
            return f"control/{command}: robot {robot.id!r} is {said} already"
        robot.retired = mode
        self._tell(command, robot=robot.id, mode=mode)
        return None

    def _zone(
        self, command: str, zone: str | None, polygon: Any, speed: float | None
    ) -> str | None:
        """Close or limit a zone (a polygon, validated) or open one; why not, or None."""
        if zone is None:
            return f"control/{command}: zone: expected a zone id, found None"
        if command == "open":
            if zone not in self.zones:
                known = ", ".join(self.zones) or "none"
                expected = f"expected a zone closed or limited ({known})"
                return f"control/open: zone: {expected}, found {zone!r}"
            del self.zones[zone]
            self._tell("open", zone=zone)
            return None
        if zone in self.zones:
            return f"control/{command}: zone {zone!r} is closed or limited already"
        top = max(m.limits.v_max for m in self.mission.models.values())
        if command == "limit" and (speed is None or not 0.0 < speed <= top):
            return f"control/limit: speed: expected a speed in (0, {top:g}] m/s, found {speed}"
        try:
            closed_zone(self.mission, zone, polygon or [], f"control/{command}")
        except ValidationError as exc:
            return said(exc.problems)
        self.zones[zone] = polygon
        self._tell(command, zone=zone, polygon=polygon, speed=speed)
        return None

    def _task_order(self, command: str, msg: Control) -> tuple[str | None, str | None]:
        """Judge a forfeit or a priority: (why not or None, a forfeit's holder)."""
        task = msg.task
        if task is None or task not in self.ledger.tasks:
            return f"control/{command}: task: expected a task of the mission, found {task!r}", None
        state = self.ledger.state(task)
        if state in (COMPLETED, CANCELED, FAILED):
            return f"control/{command}: task {task!r} is {state} already", None
        if command == "priority":
            if msg.priority is None:
                return "control/priority: priority: expected an integer, found nothing", None
            self.ledger.priority[task] = msg.priority
            return None, None
        holder = self.ledger.on(task)
        if holder is None:
            return f"control/forfeit: task {task!r}: expected a task under way, found {state}", None
        capable = self.ledger.holders.capable
        others = [r for r in self.robots.values() if r.id != holder and task in capable[r.id]]
        if not any(r.member for r in others):
            return f"control/forfeit: task {task!r}: no teammate of {holder!r} can take it", None
        return None, holder

    def view(self) -> View:
        """What control knows now, for watchers: each robot's newest state, each task's entry."""
        reporter = self.ledger.reporter
        return View(
            t=self.t,
            robots={
                r.id: RobotView(  # task, v, t, charge, pose, stopped
                    r.last.task, r.last.v, r.last.t, r.last.charge, r.last.pose, r.stopped
                )
                for r in self.robots.values()
                if r.last is not None
            },
            tasks={
                t.id: TaskView(
                    progress=t.progress,
                    holder=reporter.get(t.id),
                    done=t.done,
                    state=self.ledger.state(t.id),
                    priority=self.ledger.priority[t.id],
                )
                for t in self.ledger.tasks.values()
            },
        )

    def _tell(self, command: str, **what: Any) -> None:
        """Tell the robots an accepted change (``control/tasks``), kept for admissions."""
        told = Control(sender=CONTROL_ID, t=self.t, reason=command, **what)
        self.told.append(told)  # replayed from a recording too: a later admission needs it
        if self.going:
            self.bus.put(self.keys.control(TOLD), told)
