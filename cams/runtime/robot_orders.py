"""What a robot does with the operator's commands on tasks (a mixin of the robot process).

* ``control/cancel`` (the operator's own message): the task counts as failed here for
  good (:meth:`RobotOrders.cancel`).
* ``control/tasks`` (mission control's, once it accepted a command,
  :mod:`cams.runtime.orders`): ``add`` types the added ``[[tasks]]`` against the
  robot's mission as control did (:func:`cams.config.dispatch.with_tasks`) and gives
  each task this robot may do a behaviour set, motivation from 0; ``priority`` sets a
  task's priority in its ALLIANCE (:mod:`cams.team.priority`); ``forfeit`` makes the
  holder named let its task go: its sensory feedback for it is false until a teammate
  has claimed it (so the holder does not take it straight back), and the teammate
  resumes from the progress the team knows; ``decommission`` (``mode`` reassign or
  finish) and ``recommission`` take the robot named out of service and back
  (:meth:`RobotOrders.service`); ``close``, ``limit`` and ``open`` a zone
  (:mod:`cams.runtime.zones`).

An admission (``Admit.told``) carries everything control told so far: a restarted robot
(or one that heard nothing for a while) follows what it missed, in order.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from typing import Any

from cams.config.dispatch import with_tasks
from cams.config.mission import Mission, TaskSpec
from cams.config.registry import load_behavior
from cams.config.schema import ValidationError
from cams.net.bus import CONTROL_ID, OPERATOR_ID, Bus, Inbound, Keys
from cams.net.messages import Activity, Admit, Control
from cams.runtime.ledger import Holders
from cams.runtime.orders import FINISH, TOLD
from cams.runtime.sanity import Sense
from cams.team.alliance import Alliance
from cams.team.behavior import Behavior

log = logging.getLogger("cams.robot")


class RobotOrders:
    """The operator's part of :class:`cams.runtime.robot_process.RobotProcess`."""

    _id: str
    _mission: Mission
    bus: Bus
    keys: Keys
    alliance: Alliance
    tasks: dict[str, TaskSpec]
    behaviors: dict[str, Behavior]
    holders: Holders
    sense: Sense
    done: set[str]
    failed: set[str]
    forfeited: set[str]
    withheld: set[str]
    retired: str | None
    active: str | None
    heard: int  # control/tasks followed so far (an admission's ``told`` from there on)
    _finishing: str | None = None  # decommissioned with --finish: the task it finishes
    emit: Callable[..., None]  # the node's: an event for robot/<id>/event
    close_zone: Callable[[str, Any], None]  # cams.runtime.zones
    open_zone: Callable[[str], None]
    limit_zone: Callable[[str, Any, float], None]

    def obey(self, inbound: Inbound) -> None:
        """Act on a command about tasks, and note a teammate's claim of a forfeited task."""
        msg: Any = inbound.message
        if isinstance(msg, Activity) and msg.task in self.forfeited and msg.robot != self._id:
            self.forfeited.discard(msg.task)  # a teammate took it over: ours to claim again
            self._withhold()
        elif isinstance(msg, Admit) and msg.robot == self._id:
            for told in msg.told[self.heard :]:  # a restart: what it did not hear
                self.follow(told)
        elif inbound.kind != "control":
            return
        elif inbound.ident == "cancel" and msg.sender == OPERATOR_ID:
            self.cancel(msg.task)
        elif inbound.ident == TOLD and msg.sender == CONTROL_ID:
            self.follow(msg)

    def follow(self, msg: Control) -> None:
        """Act on one change mission control accepted (``control/tasks``)."""
        self.heard += 1
        if msg.reason == "add" and msg.tasks:
            self.add(msg.tasks)
        elif msg.reason == "cancel":
            self.cancel(msg.task)  # heard from the operator already, unless restarted
        elif msg.reason == "priority" and msg.task in self.alliance.sets:
            self.alliance.priority[msg.task] = msg.priority or 0
            self.emit("priority", task=msg.task, priority=msg.priority or 0)
        elif msg.reason == "forfeit" and msg.robot == self._id:
            self.forfeit(msg.task)
        elif msg.reason in ("decommission", "recommission") and msg.robot == self._id:
            self.service(msg.mode if msg.reason == "decommission" else None)
        elif msg.reason == "close" and msg.zone and msg.polygon:
            self.close_zone(msg.zone, msg.polygon)  # cams.runtime.zones
        elif msg.reason == "limit" and msg.zone and msg.polygon and msg.speed:
            self.limit_zone(msg.zone, msg.polygon, msg.speed)
        elif msg.reason == "open" and msg.zone:
            self.open_zone(msg.zone)

    def cancel(self, task: str | None) -> None:
        """The operator canceled ``task``: nobody is to run it, and nothing waits on it.

        It counts as failed here, so its sensory feedback is false for good: the holder
        lets go at its next ALLIANCE update (its behaviour's ``stop``, zero velocity),
        nobody takes it up, and no task depending on it becomes ready (``canceled``).
        """
        if task not in self.tasks or task in self.done or task in self.failed:
            return
        self.failed.add(task)
        log.warning("task %s canceled by the operator", task)
        self.emit("canceled", task=task, by="operator", holding=task == self.active)

    def forfeit(self, task: str | None) -> None:
        """Let ``task`` go at the next ALLIANCE update, until a teammate has claimed it."""
        if task is None or task != self.active:
            return  # let go already: nothing to forfeit
        self.forfeited.add(task)
        self._withhold()
        log.warning("task %s forfeited by the operator's order", task)
        self.emit("forfeited", task=task, by="operator")

    def service(self, mode: str | None) -> None:
        """Out of service (``mode``: :data:`REASSIGN` or :data:`FINISH`), or back (None).

        Out of service, every set's feedback is false (with ``finish``, but the task it
        holds), so it lets its task go at its next ALLIANCE update (a teammate takes it
        over) or finishes it, and claims nothing after. It stays on the bus, idle: its
        body is a teammate's obstacle as any robot's, and when its process ends its last
        pose stays one (:meth:`cams.runtime.traffic.Traffic.lost`).
        """
        if mode == self.retired:
            return
        self.retired = mode
        self._finishing = self.active if mode == FINISH else None
        self._withhold()
        if mode is None:
            log.warning("recommissioned by the operator: taking tasks again")
            self.emit("recommissioned", task=None, by="operator")
        else:
            log.warning("decommissioned by the operator (%s): taking no more tasks", mode)
            self.emit("decommissioned", task=None, by="operator", mode=mode, held=self.active)

    def _withhold(self) -> None:
        """The sets whose feedback the operator holds false: forfeited, or out of service."""
        retired = set(self.tasks) - {self._finishing} if self.retired is not None else set()
        self.withheld = self.forfeited | retired

    def add(self, text: str) -> None:
        """Take in tasks mission control accepted: a behaviour set for each this robot may do."""
        try:
            self._mission, ids = with_tasks(self._mission, text, "control/tasks")
        except ValidationError as exc:  # control accepted it: another mission file than control's
            log.error("tasks added by mission control do not fit this robot's mission: %s", exc)
            return
        new = [t for t in self._mission.tasks if t.id in ids]
        self.holders.add(new)
        self.sense.tasks = frozenset(t.id for t in self._mission.tasks)
        robot = self._mission.robot(self._id)
        params = self._mission.alliance[self._id]
        for task in new:
            if task.behavior not in robot.behaviors:
                continue
            self.alliance.add_set(task.id, params[task.behavior], task.priority)
            self.tasks[task.id] = task
            behavior = load_behavior(task.behavior)()
            behavior.setup(self)  # the node is the RobotHandle
            self.behaviors[task.id] = behavior
            self.bus.declare(self.keys.progress(self._id, task.id))
        self._withhold()  # out of service: the new ones too
        self.emit("tasks_added", task=None, tasks=ids)
