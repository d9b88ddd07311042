"""Riding out the loss of a router: a client session that knows several of them.

A zenoh client holds one router at a time and moves to the next of its
``connect`` endpoints when that one goes away (about 10-50 ms on loopback).
Two things of the move would reach CAMS, and this module hides both:

- a sample in flight to the dead router is lost, although reliable. With
  several routers every publisher is a zenoh-ext *advanced* publisher keeping
  its last :data:`CACHE` samples and announcing its last sequence number every
  :data:`HEARTBEAT` s, and every subscriber an advanced subscriber that asks for
  what it missed: the lockstep never waits for a message that is gone.
  A subscriber declared later (a restarted control or robot, a reopened session)
  is handed what the publishers still cache: stale for it, and dropped by the
  checks it already has (control on resume drops what its recording holds; a
  robot's sender and sense checks drop a stale holder's progress or an old tick).
- every liveliness token seen through the dead router goes away and comes back
  once the move is done. :class:`Relink` holds such a loss for :data:`RELINK`
  wall seconds and forgets it if the token is back by then, so neither mission
  control nor a robot takes a teammate for lost.
"""

from __future__ import annotations

import queue
import time
from collections.abc import Callable
from typing import Any

import zenoh
import zenoh.ext

#: Samples an advanced publisher keeps per key for recovery: the lockstep stops at a lost
#: one, so a move loses at most a tick's worth per key (a robot's events of one tick);
#: a subscriber declared later (a process that rejoins) is handed these too.
CACHE = 16
#: Wall seconds between sequence-number announcements. Periodic, not sporadic: a
#: sporadic one is sent once per change, and lost with the router it went through.
HEARTBEAT = 0.25
RELINK = 2.0  # wall seconds a token may be gone while a client moves to another router

Item = tuple[str, bytes | None, float, bool | None]  # what the bus queues: key, payload, t, alive


def publisher(session: zenoh.Session, key: str, qos: dict[str, Any]) -> Any:
    """A publisher whose samples a subscriber can recover after a router is lost."""
    return zenoh.ext.declare_advanced_publisher(
        session,
        key,
        cache=zenoh.ext.CacheConfig(CACHE),
        sample_miss_detection=zenoh.ext.MissDetectionConfig(
            heartbeat=HEARTBEAT, sporadic_heartbeat=None
        ),
        publisher_detection=True,
        **qos,
    )


def subscriber(
    session: zenoh.Session, key_expr: str, handler: Callable[[zenoh.Sample], None]
) -> Any:
    """A subscriber that asks advanced publishers for the samples it missed."""
    return zenoh.ext.declare_advanced_subscriber(
        session,
        key_expr,
        handler,
        recovery=zenoh.ext.RecoveryConfig(periodic_queries=None, heartbeat=True),
        subscriber_detection=True,
    )


class Relink:
    """Liveliness through a move between routers: a loss counts only if it lasts ``grace``."""

    def __init__(self, grace: float = RELINK):
        self.grace = grace
        self._held: dict[str, tuple[Item, float]] = {}  # key -> (the loss, when it counts)

    def take(self, inbox: queue.SimpleQueue[Item], timeout: float | None) -> Item:
        """The next item of ``inbox``, or a held loss whose grace is over; Empty on timeout."""
        deadline = None if timeout is None else time.monotonic() + timeout
        while True:
            now = time.monotonic()
            if self._held:
                key, (item, due) = min(self._held.items(), key=lambda kv: kv[1][1])
                if due <= now:
                    del self._held[key]
                    return item
            dues = [d for _, d in self._held.values()]
            waits = [t - now for t in (deadline, *dues) if t is not None]
            wait = min(waits) if waits else None
            try:
                now_only = wait is not None and wait <= 0
                item = inbox.get_nowait() if now_only else inbox.get(timeout=wait)
            except queue.Empty:
                if deadline is not None and time.monotonic() >= deadline:
                    raise
                continue
            key, _, _, alive = item
            if alive is False:
                self._held[key] = (item, time.monotonic() + self.grace)
            elif alive and key in self._held:
                del self._held[key]  # back within the grace: the move went unnoticed
            else:
                return item
