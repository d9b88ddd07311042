"""One subscription per host for what every robot hears: decoded once, handed to each node.

A host process (``cams host``) runs several robot nodes, each with its own zenoh
session and liveliness token. Were each node to subscribe to the team's keys,
every message would reach the host once per node over loopback and be decoded
once per node: the cost that grows with the square of the fleet. The host's
:class:`Fanout` subscribes once, on a session of its own, decodes (and checks the
sender of) each sample on its own thread and puts the decoded message on the queue
of every node bus attached to it, as one batch of all that came meanwhile (a node
wakes once per batch, not once per message). A node's own keys (its admission) and its
liveliness watch stay on its own session; a node whose bus closes (a partition)
is detached and hears nothing until it attaches again.
"""

from __future__ import annotations

import queue
import threading
from collections.abc import Callable, Sequence
from typing import Any

from cams.net.bus import Bus, BusConfig, Inbound, Keys
from cams.net.senders import SenderCheck


class Fanout:
    """The host's receiving session for ``exprs``, and the node queues it feeds."""

    def __init__(
        self,
        keys: Keys,
        config: BusConfig,
        senders: SenderCheck,
        exprs: Sequence[str],
        observe: Callable[[Inbound], None] | None = None,
    ):
        """``observe`` sees each message first, on the fan-out thread (the host's fault switch)."""
        self._exprs = frozenset(exprs)
        self._observe = observe
        self._queues: list[queue.SimpleQueue[Any]] = []
        self._lock = threading.Lock()
        self._closed = threading.Event()
        self._bus = Bus(keys, config, senders)
        for expr in exprs:
            self._bus.subscribe(expr)
        self._thread = threading.Thread(target=self._serve, name="fanout", daemon=True)
        self._thread.start()

    def serves(self, key_expr: str) -> bool:
        """Whether a node hears ``key_expr`` through the fan-out."""
        return key_expr in self._exprs

    def attach(self, inbox: queue.SimpleQueue[Any]) -> None:
        """Put every message heard from now on on ``inbox`` too (once, however often asked)."""
        with self._lock:
            if all(q is not inbox for q in self._queues):
                self._queues.append(inbox)

    def detach(self, inbox: queue.SimpleQueue[Any]) -> None:
        """Stop feeding ``inbox``."""
        with self._lock:
            self._queues = [q for q in self._queues if q is not inbox]

    def _serve(self) -> None:
        while not self._closed.is_set():
            first = self._bus.poll(0.2)
            if first is None:
                continue
            batch = [first, *self._bus.drain()]  # all that came meanwhile: one wake-up per node
            if self._observe is not None:
                for inbound in batch:
                    self._observe(inbound)
            with self._lock:
                inboxes = tuple(self._queues)
            for inbox in inboxes:
                inbox.put(batch)

    def close(self) -> None:
        """Stop the fan-out thread and close its session."""
        self._closed.set()
        self._thread.join()
        self._bus.close()
