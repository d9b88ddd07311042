"""Mission control restarted on its run directory: the mission rebuilt from its recording.

Everything control knew is in ``bus.msgpack``: the ticks it published, every
robot's states (its pose, distance, energy and the tick it acknowledged), the
activity and progress that keep the task ledger, and who was alive. Replaying
the recording through control's own handling rebuilds the ledger, the clock
(the last tick published), each robot's last known state and the contacts; the robots alive
when the recording stops are waited for again (they kept their state, see
``cams robot --control-timeout``), and the clock carries on from the next tick.
A mission whose recording holds ``control/end`` is over and cannot be resumed.
A sample already in the recording that comes again (zenoh-ext recovery hands a
new subscriber what the publishers still cache) is neither recorded nor counted
twice.

On the field clock there is no tick to go on from: the robots kept their own
time, so control, rebuilt, catches up from what they broadcast (their states,
and the finishes their activities report: :meth:`cams.runtime.ledger.TaskLedger.catch_up`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Protocol

from cams.net.bus import CONTROL_ID, Bus
from cams.net.messages import Clock, Event
from cams.net.record import LOG, read_recording
from cams.runtime.contact import Contacts
from cams.runtime.ledger import RobotEntry


class Resumable(Protocol):
    """What of mission control a resume fills in (:class:`cams.runtime.mission_control`)."""

    bus: Bus
    robots: dict[str, RobotEntry]
    tick: int
    t: float
    replayed: set[int]
    wall: bool
    contacts: Contacts

    def handle(self, inbound: Any) -> None: ...  # noqa: D102 (control's own handling)
    def touch(self, replay: bool = False) -> None: ...  # noqa: D102 (contacts, quietly)


class CannotResume(ValueError):
    """The run directory holds nothing to resume, or a mission that already ended."""


def recorded(run_dir: Path) -> bool:
    """Whether the run directory already holds a recording."""
    log = Path(run_dir) / LOG
    return log.is_file() and log.stat().st_size > 0


def rebuild(control: Resumable, run_dir: Path) -> int:
    """Replay the recording into ``control`` (without recording it again); the records read.

    Raises:
        CannotResume: no recording, no tick in it, or the mission ended.
    """
    if not recorded(run_dir):
        raise CannotResume(f"{run_dir}: no recording ({LOG}) to resume")
    alive: dict[str, bool] = {}
    n, started = 0, False
    for rec in read_recording(run_dir):
        n += 1
        if rec.payload is not None:  # a sample a publisher's cache may hand us again
            control.replayed.add(hash((rec.key, rec.payload)))
        inbound = control.bus.decode((rec.key, rec.payload, rec.received, rec.alive))
        if inbound is None:
            continue
        msg = inbound.message
        if inbound.kind == "alive":
            alive[inbound.ident or ""] = bool(inbound.alive)
        elif isinstance(msg, Clock):
            control.touch(replay=True)  # the gaps of the tick before: no contact twice
            control.tick, control.t = msg.tick, msg.t
        elif inbound.kind == "control" and getattr(msg, "sender", None) == CONTROL_ID:
            started = started or inbound.ident == "start"
            if inbound.ident == "end":
                raise CannotResume(
                    f"{run_dir}: the mission already ended ({getattr(msg, 'reason', '')})"
                )
        elif isinstance(msg, Event):  # logged once; nothing to redo but count contacts
            control.contacts.recorded(msg)
        else:
            control.handle(inbound)
    control.touch(replay=True)  # the pairs overlapping now are contacts already counted
    if control.tick == 0 and not (control.wall and started):
        what = "control/start" if control.wall else "clock tick"
        raise CannotResume(f"{run_dir}: no {what} was recorded; start the mission afresh")
    for robot in control.robots.values():
        robot.alive = False  # until its token is seen again
        robot.joined = not alive.get(robot.id, False)  # wait only for those alive at the end
    return n
