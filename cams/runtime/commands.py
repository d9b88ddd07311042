"""The operator's commands as plain functions: what ``cams`` verbs and a console call.

Each takes an open :class:`cams.net.bus.Bus` of the mission, joined as the operator
(with ``--secure``, the ``operator`` identity: the access-control list lets only it
say these), and reads that bus's queue until it has its answer, so give each call a
bus no one else polls meanwhile. A command is put once whoever is to act on it holds
its liveliness token (so that the router routes it there).

* :func:`order`: a command mission control answers (:data:`cams.runtime.orders.ANSWERED`:
  cancel, add, forfeit, priority, finish, decommission, recommission, close, open,
  limit): a
  :class:`Reply`,
  accepted or refused with the reason, or no answer within the timeout. Each carries a
  fresh ``ref``, which the reply names again, so that no other command's answer is
  taken for its own.
* :func:`say`: a command nobody answers (pause, resume, stop, release): whether it was
  put (its addressee was on the bus).
* :func:`view`: mission control's newest view (every task's state, progress, holder).
"""

from __future__ import annotations

import secrets
import time
from collections.abc import Collection
from dataclasses import dataclass

from cams.net.bus import CONTROL_ID, OPERATOR_ID, Bus
from cams.net.messages import Control, View
from cams.runtime.orders import ACCEPTED

TIMEOUT = 30.0  # wall seconds to see the addressee and to hear the answer


@dataclass(frozen=True)
class Reply:
    """Mission control's answer: ``accepted`` True or False, or None: nothing answered.

    ``reason``: the refusal, or what was missing.
    """

    accepted: bool | None
    reason: str


def order(
    bus: Bus,
    command: str,
    *,
    task: str | None = None,
    tasks: str | None = None,
    priority: int | None = None,
    robot: str | None = None,
    mode: str | None = None,
    zone: str | None = None,
    polygon: list[list[float]] | None = None,
    speed: float | None = None,
    reason: str = "",
    timeout: float = TIMEOUT,
) -> Reply:
    """Put ``control/<command>`` and wait for mission control's reply to it."""
    bus.subscribe(bus.keys.control("reply"))
    ref = secrets.token_hex(8)
    message = Control(
        sender=OPERATOR_ID,
        t=0.0,
        reason=reason,
        robot=robot,
        task=task,
        tasks=tasks,
        priority=priority,
        ref=ref,
        mode=mode,
        zone=zone,
        polygon=polygon,
        speed=speed,
    )
    deadline = time.monotonic() + timeout
    if not _present(bus, {CONTROL_ID}, deadline):
        return Reply(None, f"mission control not on the bus within {timeout:g} s; nothing sent")
    bus.put(bus.keys.control(command), message)
    while (left := deadline - time.monotonic()) > 0:
        got = bus.poll(left)
        if got is not None and got.kind == "control" and got.ident == "reply":
            if getattr(got.message, "ref", None) == ref:
                said = got.message.reason  # type: ignore[union-attr]
                return Reply(said == ACCEPTED, said)
    return Reply(None, f"sent control/{command}; no answer within {timeout:g} s")


def say(
    bus: Bus,
    command: str,
    whom: Collection[str],
    *,
    robot: str | None = None,
    reason: str = "",
    timeout: float = TIMEOUT,
) -> bool:
    """Put ``control/<command>`` once any of ``whom`` is on the bus; whether it was put."""
    if not _present(bus, set(whom), time.monotonic() + timeout):
        return False
    bus.put(
        bus.keys.control(command), Control(sender=OPERATOR_ID, t=0.0, reason=reason, robot=robot)
    )
    return True


def view(bus: Bus, timeout: float = TIMEOUT) -> View | None:
    """Mission control's next view (a few come a second), or None within ``timeout``."""
    bus.subscribe(bus.keys.view())
    deadline = time.monotonic() + timeout
    while (left := deadline - time.monotonic()) > 0:
        got = bus.poll(left)
        if got is not None and isinstance(got.message, View):
            return got.message
    return None


def _present(bus: Bus, wanted: set[str], deadline: float) -> bool:
    """Wait until one of ``wanted`` holds its liveliness token; False at the deadline."""
    bus.watch_liveliness(bus.keys.alive())  # those present now included
    while (left := deadline - time.monotonic()) > 0:
        got = bus.poll(left)
        if got is not None and got.kind == "alive" and got.alive and got.ident in wanted:
            return True
    return False
