"""A robot's calls into its behaviours: each told why it stops, each fault an event.

A behaviour is a plug-in: its bugs must explain themselves instead of ending the
robot's process with a bare exit code. So the node calls ``start``, ``step`` and
``stop`` through :class:`Lifecycle`:

* ``stop(reason)`` says why (:data:`REASONS`): ``done`` after SUCCESS, ``failed``
  after FAILURE or a fault, ``preempted`` when ALLIANCE switched, ``canceled`` by
  the operator, ``shutdown`` when the robot ends. A behaviour written before
  reasons existed (``def stop(self)``) is called without one.
* A call that raises becomes a ``behavior_error`` event (the exception's type,
  message and the plug-in's innermost frame, ``file:line in function``); the task
  fails for this robot (a teammate may take it up) and the robot goes on.
* A ``step`` that runs longer than ``[mission] step_budget`` wall seconds is a
  ``step_overrun`` event with the frame it is in: told on the bus by a watchdog
  thread while it is still stuck (the robot's own loop is not running then), or
  by the robot once it returns.

Mission control keeps these events in the robot's summary entry and ``cams run``
prints them with its report, for robots of a shared host as for the others.
"""

from __future__ import annotations

import functools
import inspect
import logging
import sys
import threading
import time
import traceback
import weakref
from types import FrameType, TracebackType
from typing import Any

from cams.net.messages import Event, plain
from cams.team.behavior import Behavior, Status, StepResult

log = logging.getLogger("cams.robot")

DONE, PREEMPTED, FAILED, CANCELED, SHUTDOWN = "done", "preempted", "failed", "canceled", "shutdown"
REASONS = (DONE, PREEMPTED, FAILED, CANCELED, SHUTDOWN)  # what ``stop(reason)`` is told
FAULTS = ("behavior_error", "step_overrun")  # the events kept in summary.json


@functools.cache
def _takes_reason(cls: type) -> bool:
    """Whether ``cls.stop`` takes the reason (a behaviour of before: ``def stop(self)``)."""
    try:
        params = list(inspect.signature(cls.stop).parameters.values())[1:]
    except (TypeError, ValueError):
        return True
    return any(p.kind in (p.VAR_POSITIONAL, p.VAR_KEYWORD) for p in params) or bool(params)


def call_stop(behavior: Behavior, reason: str) -> None:
    """``behavior.stop(reason)``, or ``stop()`` for a behaviour written before reasons."""
    if _takes_reason(type(behavior)):
        behavior.stop(reason)
    else:
        behavior.stop()


def plugin_frame(frames: list[traceback.FrameSummary], behavior: Behavior) -> str:
    """``file:line in function`` of the innermost frame in the behaviour's own module.

    Where the behaviour's module has none (the fault is in what it called, and
    its own frames are outer), the innermost of those; else the innermost frame.
    """
    own = inspect.getsourcefile(type(behavior)) or ""
    mine = [f for f in frames if f.filename == own] or frames
    if not mine:
        return ""
    f = mine[-1]
    return f"{f.filename}:{f.lineno} in {f.name}"


class Lifecycle:
    """One robot node's calls into its behaviours, guarded, timed and explained."""

    def __init__(self, node: Any, budget: float):
        """``node`` is the robot node (``emit``, ``bus``, ``keys``, ``id``, ``time``)."""
        self.node, self.budget = node, budget
        self._lock = threading.Lock()
        self._step: tuple[float, int, Behavior, str] | None = None  # began, thread, who, task
        self._told = False  # this step's overrun was told already
        _watchdog().watch(self)

    def stop(self, behavior: Behavior, task: str | None, reason: str) -> None:
        """``behavior.stop(reason)`` (or ``stop()`` for an old one); a raise is an event."""
        try:
            call_stop(behavior, reason)
        except Exception as exc:  # a plug-in's bug: told, and the robot left standing
            self.error(behavior, task, "stop", exc)
            self.node.drive(0.0, 0.0)

    def start(self, behavior: Behavior, task: Any, progress: float) -> bool:
        """``behavior.start``; False (an event told) if it raised."""
        try:
            behavior.start(task, progress)
        except Exception as exc:
            self.error(behavior, task.id, "start", exc)
            return False
        return True

    def step(self, behavior: Behavior, task: str, h: float) -> StepResult:
        """``behavior.step(h)``, timed against the budget; FAILURE (an event told) if it raised."""
        began = time.monotonic()
        with self._lock:
            self._step, self._told = (began, threading.get_ident(), behavior, task), False
        try:
            result = behavior.step(h)
        except Exception as exc:
            self.error(behavior, task, "step", exc)
            result = StepResult(Status.FAILURE, self.node.task_progress(task))
        finally:
            with self._lock:
                self._step, told = None, self._told
        took = time.monotonic() - began
        if took > self.budget and not told:  # the watchdog had not looked yet: where step is
            code = type(behavior).step.__code__
            frame = f"{code.co_filename}:{code.co_firstlineno} in {code.co_name}"
            self.node.emit("step_overrun", task=task, **self._overrun(behavior, took, frame))
        return result

    def error(self, behavior: Behavior, task: str | None, call: str, exc: BaseException) -> None:
        """Tell a behaviour's exception: an event with its type, message and plug-in frame."""
        frames = traceback.extract_tb(exc.__traceback__)
        frame = plugin_frame(frames, behavior)
        log.error(
            "behaviour %s raised in %s: %s: %s (%s)",
            _name(behavior),
            call,
            type(exc).__name__,
            exc,
            frame,
            exc_info=_info(exc),
        )
        self.node.emit(
            "behavior_error",
            task=task,
            behavior=_name(behavior),
            call=call,
            error=type(exc).__name__,
            message=str(exc),
            frame=frame,
        )

    def _overrun(self, behavior: Behavior, took: float, frame: str) -> dict[str, Any]:
        return {
            "behavior": _name(behavior),
            "budget": self.budget,
            "wall": round(took, 3),
            "frame": frame,
        }

    def overdue(self, now: float, frames: dict[int, FrameType]) -> None:
        """The watchdog's look: a step past its budget is told on the bus, once."""
        with self._lock:
            if self._step is None or self._told or now - self._step[0] <= self.budget:
                return
            began, thread, behavior, task = self._step
            self._told = True
        stack = traceback.extract_stack(frames[thread]) if thread in frames else []
        detail = self._overrun(behavior, now - began, plugin_frame(stack, behavior))
        log.error("behaviour %s: step overran its budget: %s", _name(behavior), detail)
        node = self.node
        event = Event(
            robot=node.id, t=node.time, event="step_overrun", task=task, detail=plain(detail)
        )
        try:
            node.bus.put(node.keys.event(node.id), event)
        except Exception as exc:  # the bus closed under it: the log has it
            log.warning("could not tell the overrun: %s", exc)

    def shutdown(self) -> None:
        """The robot ends: its active behaviour is told ``shutdown``; no more watching."""
        node = self.node
        if node.active is not None:
            active, node.active = node.active, None
            self.stop(node.behaviors[active], active, SHUTDOWN)
        _watchdog().forget(self)


def _name(behavior: Behavior) -> str:
    return behavior.name or type(behavior).__name__


def _info(exc: BaseException) -> tuple[type[BaseException], BaseException, TracebackType | None]:
    return type(exc), exc, exc.__traceback__


class _Watchdog:
    """One thread per process that looks at every node's step in progress, a few times a budget.

    It runs while some node is watched, and ends once the last one has shut down
    (:meth:`Lifecycle.shutdown`) or is gone: nodes are held weakly, so one a test
    drops does not keep the thread.
    """

    def __init__(self) -> None:
        self._nodes: weakref.WeakSet[Lifecycle] = weakref.WeakSet()
        self._lock = threading.Lock()
        self._changed = threading.Event()
        self._thread: threading.Thread | None = None

    def watch(self, lifecycle: Lifecycle) -> None:
        with self._lock:
            self._nodes.add(lifecycle)
            if self._thread is None:
                self._thread = threading.Thread(target=self._run, name="step-watchdog", daemon=True)
                self._thread.start()

    def forget(self, lifecycle: Lifecycle) -> None:
        with self._lock:
            self._nodes.discard(lifecycle)
            thread = self._thread if not self._nodes else None
        self._changed.set()
        if thread is not None and thread is not threading.current_thread():
            thread.join()

    def _run(self) -> None:
        while (period := self._period()) is not None:  # no node held while it waits
            self._changed.wait(period)
            self._changed.clear()
            now = time.monotonic()
            with self._lock:
                stepping = [n for n in self._nodes if n._step is not None]
            if stepping:
                frames = sys._current_frames()
                for n in stepping:
                    n.overdue(now, frames)
            del stepping

    def _period(self) -> float | None:
        """A quarter of the shortest budget watched; None (the thread ends) with none left."""
        with self._lock:
            budgets = [n.budget for n in self._nodes]
            if not budgets:
                self._thread = None
                return None
        return max(min(budgets) / 4, 0.01)


@functools.cache
def _watchdog() -> _Watchdog:
    return _Watchdog()
