"""Robot-side faults the launcher injects: freeze, mute and partition, each by a signal.

A robot-side fault must reach the robot's process without the bus (a partition
closes it), so ``cams run`` sends the kind's signal when the fault strikes and
the same signal again when it ends (:data:`SIGNALS`). The handler only queues
the kind; the node acts on it in its own loop (:meth:`FaultSwitch.take`):

* ``freeze``: the main loop blocks until the signal comes again; zenoh stays up.
* ``mute``: the node keeps stepping but publishes nothing until the signal comes again.
* ``partition``: the node closes its zenoh session, blocks, then opens a new one.

Zenoh's threads are started with these signals blocked (:meth:`FaultSwitch.shielded`),
so the signals reach the main thread, where a blocked node waits for the end
with ``sigtimedwait``.

A robot of a shared host (``cams host``) cannot take a signal of its own: its
faults come by the bus to the host, which hands each kind to that robot's
:class:`HostSwitch`; ``kill`` then ends its node at once (:class:`Killed`), and
a held node yields to the host's loop, which steps the others meanwhile.
"""

from __future__ import annotations

import collections
import contextlib
import signal
import threading
import time
from collections.abc import Iterator
from typing import Any

#: Real-time signals: they queue, so a start and an end sent close together both arrive.
SIGNALS: dict[str, int] = {
    "freeze": signal.SIGRTMIN + 1,
    "mute": signal.SIGRTMIN + 2,
    "partition": signal.SIGRTMIN + 3,
}
_KIND_OF = {sig: kind for kind, sig in SIGNALS.items()}


class Killed(Exception):
    """A hosted robot's kill fault: its node ends at once, without a goodbye."""


class Switch:
    """Fault kinds queued as they come and taken by the node between messages."""

    def __init__(self) -> None:
        self._queue: collections.deque[str] = collections.deque()

    def take(self) -> str | None:
        """The next fault kind signalled, or None."""
        return self._queue.popleft() if self._queue else None

    def pending(self) -> bool:
        """Whether a fault kind has come that the node has not taken yet."""
        return bool(self._queue)

    def hold(self, kind: str) -> Iterator[float]:
        """Until ``kind`` comes again (the fault's end); yields the time to look again by.

        A node on a thread of its own blocks in it instead of yielding.
        """
        raise NotImplementedError


class HostSwitch(Switch):
    """The faults of one robot of a shared host, put as the host's fan-out hears them.

    ``bell`` wakes the host's loop when a kind comes.
    """

    def __init__(self, bell: threading.Event) -> None:
        super().__init__()
        self._bell = bell

    def put(self, kind: str) -> None:
        """Queue ``kind`` (a strike, or the end of one held)."""
        self._queue.append(kind)
        self._bell.set()

    def hold(self, kind: str) -> Iterator[float]:
        """Yield to the host's loop until ``kind`` comes again."""
        while kind not in self._queue:
            yield time.monotonic() + 0.5
        self._queue.remove(kind)


class FaultSwitch(Switch):
    """The fault signals of one robot process: queued as they come, taken by the node."""

    def install(self) -> FaultSwitch:
        """Handle every signal of :data:`SIGNALS` (main thread only)."""
        for sig in SIGNALS.values():
            signal.signal(sig, self._on_signal)
        return self

    def _on_signal(self, signum: int, frame: Any) -> None:
        self._queue.append(_KIND_OF[signum])

    @contextlib.contextmanager
    def shielded(self) -> Iterator[None]:
        """Block the fault signals while threads are started (e.g. a zenoh session opens)."""
        signal.pthread_sigmask(signal.SIG_BLOCK, set(SIGNALS.values()))
        try:
            yield
        finally:
            signal.pthread_sigmask(signal.SIG_UNBLOCK, set(SIGNALS.values()))

    def hold(self, kind: str) -> Iterator[float]:
        """Block this thread until ``kind``'s signal comes again (the fault's end)."""
        sig = SIGNALS[kind]
        signal.pthread_sigmask(signal.SIG_BLOCK, {sig})
        try:
            # taken here, or (sent to a thread started before the shield, e.g. a
            # BLAS worker) handled and queued by the handler once this returns
            while kind not in self._queue and signal.sigtimedwait({sig}, 0.5) is None:
                signal.pthread_sigmask(signal.SIG_UNBLOCK, {sig})  # let the handler run
                signal.pthread_sigmask(signal.SIG_BLOCK, {sig})
            if kind in self._queue:
                self._queue.remove(kind)
        finally:
            signal.pthread_sigmask(signal.SIG_UNBLOCK, {sig})
        yield from ()  # the process is this robot's alone: nothing else to step meanwhile
