"""One subscription per host for what every robot hears: decoded once, handed to each node.

A host process (``cams host``) runs several robot nodes, each with its own zenoh
session and liveliness token. Were each node to subscribe to the team's keys,
every message would reach the host once per node over loopback and be decoded
once per node: the cost that grows with the square of the fleet. The host's
:class:`Fanout` subscribes once, on a session of its own. Its zenoh callbacks
only enqueue; the host's loop calls :meth:`Fanout.pump` before it steps its
nodes, which decodes (and checks the sender of) each sample on that thread and
appends the decoded batch to the inbox of every node bus attached to it. A
node's own keys (its admission) and its liveliness watch stay on its own
session; a node whose bus closes (a partition) is detached and hears nothing
until it attaches again.
"""

from __future__ import annotations

import collections
import threading
from collections.abc import Callable, Sequence
from typing import Any

from cams.net.bus import Bus, BusConfig, Inbound, Keys
from cams.net.senders import SenderCheck


class Fanout:
    """The host's receiving session for ``exprs``, and the node inboxes it feeds."""

    def __init__(
        self,
        keys: Keys,
        config: BusConfig,
        senders: SenderCheck,
        exprs: Sequence[str],
        observe: Callable[[Inbound], None] | None = None,
        bell: threading.Event | None = None,
    ):
        """``observe`` sees each message first (the host's sense check and fault switch).

        ``bell`` is set whenever a sample comes (the host's loop waits on it).
        """
        self._exprs = frozenset(exprs)
        self._observe = observe
        self._inboxes: list[collections.deque[Any]] = []
        self._bus = Bus(keys, config, senders, bell=bell)
        for expr in exprs:
            self._bus.subscribe(expr)

    def serves(self, key_expr: str) -> bool:
        """Whether a node hears ``key_expr`` through the fan-out."""
        return key_expr in self._exprs

    def attach(self, inbox: collections.deque[Any]) -> None:
        """Append every message heard from now on to ``inbox`` too (once, however often asked)."""
        if all(q is not inbox for q in self._inboxes):
            self._inboxes.append(inbox)

    def detach(self, inbox: collections.deque[Any]) -> None:
        """Stop feeding ``inbox``."""
        self._inboxes = [q for q in self._inboxes if q is not inbox]

    def pump(self) -> int:
        """Decode what has come and hand it to every attached inbox; how many messages."""
        batch = list(self._bus.drain())
        if batch:
            if self._observe is not None:
                for inbound in batch:
                    self._observe(inbound)
            for inbox in self._inboxes:
                inbox.extend(batch)
        return len(batch)

    def close(self) -> None:
        """Close the fan-out's session."""
        self._bus.close()
