"""The zenoh bus: one session per process, the key expressions, and the inbound queue.

Every CAMS process (robot node, mission control, launcher fault injector, replay)
opens exactly one :class:`Bus`, after any child process has been spawned. Zenoh
callbacks only enqueue ``(key, payload bytes, receive time)``; the node's own
thread decodes with :mod:`cams.net.messages` in :meth:`Bus.poll`, where a malformed
payload is dropped, counted and logged once per sender key.

Key expressions (DESIGN §7) live in :class:`cams.net.keys.Keys` and nowhere else.
"""

from __future__ import annotations

import collections
import functools
import json
import logging
import queue
import socket
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import zenoh

from cams.net import failover, messages
from cams.net.access import zenoh_settings
from cams.net.credentials import CONTROL_ID, OPERATOR_ID, open_dir
from cams.net.keys import Keys
from cams.net.messages import MalformedMessage, Message
from cams.net.senders import SenderCheck

log = logging.getLogger("cams.bus")

MODES = ("peer", "client", "router")
__all__ = ["CONTROL_ID", "OPERATOR_ID", "Keys"]  # re-exported: what every process names
#: Quality of service of every CAMS publisher (a raw peer in a benchmark uses the same);
#: zenoh-python's own default reliability is best effort.
PUBLISH_QOS: dict[str, Any] = {
    "congestion_control": zenoh.CongestionControl.BLOCK,
    "reliability": zenoh.Reliability.RELIABLE,
}


def free_endpoint(host: str = "127.0.0.1") -> str:
    """A ``tcp/<host>:<port>`` endpoint on a port that is free now (never zenoh's 7447)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        return f"tcp/{host}:{s.getsockname()[1]}"


#: How often to retry a connect endpoint: zenoh's default backs off to 4 s, longer than a
#: short mission at full speed lasts, and slows every start.
RETRY = {"period_init_ms": 100, "period_max_ms": 1000, "period_increase_factor": 2}


@dataclass(frozen=True)
class BusConfig:
    """How a process joins the bus: zenoh mode, endpoints, scouting, extra config.

    Multicast scouting stays off unless asked for; tests and the launcher use
    explicit ``tcp/127.0.0.1:<port>`` endpoints.
    """

    mode: str = "peer"
    listen: tuple[str, ...] = ()
    connect: tuple[str, ...] = ()
    multicast: bool = False
    zenoh_config: Path | None = None  # a zenoh JSON5 file (TLS, auth), overlaid first
    security: Path | None = None  # a `cams secure init` directory: who we are on the wire
    identity: str | None = None  # whose credentials of ``security`` to use
    connect_timeout: float | None = None  # seconds to reach a connect endpoint (None: forever)

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise ValueError(f"zenoh mode must be one of {', '.join(MODES)}, not {self.mode!r}")
        for ep in self.listen + self.connect:
            if "/" not in ep:
                raise ValueError(
                    f"zenoh endpoint {ep!r} is not of the form proto/address "
                    "(e.g. tcp/127.0.0.1:7500)"
                )

    def to_zenoh(self) -> zenoh.Config:
        """The zenoh configuration: the file (if any), security, then mode, endpoints, scouting.

        Endpoints given here replace the file's; without any, the file's stay.

        Raises:
            SecurityError: the security directory is missing or lacks the identity.
        """
        conf = zenoh.Config.from_file(str(self.zenoh_config)) if self.zenoh_config else None
        conf = conf or zenoh.Config()
        if self.security is not None:
            sec = open_dir(self.security)
            robots = [i for i in sec.identities if i not in (CONTROL_ID, OPERATOR_ID)]
            for key, value in zenoh_settings(sec, self.identity or "", robots).items():
                conf.insert_json5(key, json.dumps(value))
        conf.insert_json5("mode", json.dumps(self.mode))
        if self.listen or not self.zenoh_config:
            conf.insert_json5("listen/endpoints", json.dumps(list(self.listen)))
        if self.connect or not self.zenoh_config:
            conf.insert_json5("connect/endpoints", json.dumps(list(self.connect)))
        conf.insert_json5("scouting/multicast/enabled", json.dumps(self.multicast))
        # keep trying while the peer we connect to is starting (up to connect_timeout)
        wait = -1 if self.connect_timeout is None else round(1000 * self.connect_timeout)
        conf.insert_json5("connect/timeout_ms", json.dumps(wait))
        if conf.get_json("connect/retry") == "null":  # unless the file says how often
            conf.insert_json5("connect/retry", json.dumps(RETRY))
        return conf

    @property
    def failover(self) -> bool:
        """A client that knows several routers: it moves to the next when one is lost."""
        return self.mode == "client" and len(self.connect) > 1

    def endpoints(self) -> list[str]:
        """The endpoints this process will use: the command line's, else the file's."""
        if self.listen or self.connect or self.zenoh_config is None:
            return [*self.listen, *self.connect]
        try:
            conf, default = zenoh.Config.from_file(str(self.zenoh_config)), zenoh.Config()
        except zenoh.ZError as exc:
            raise ValueError(f"{self.zenoh_config}: not a zenoh configuration: {exc}") from None
        found: list[str] = []
        for way in ("listen", "connect"):
            eps = conf.get_json(f"{way}/endpoints")
            if eps != default.get_json(f"{way}/endpoints"):  # set in the file
                eps = json.loads(eps)
                found += eps.get(self.mode, []) if isinstance(eps, dict) else eps
        return found


class BusRefused(RuntimeError):
    """Zenoh would not open the session: the router refused us, or nobody answered in time."""

    def __init__(self, config: BusConfig, exc: Exception):
        who = f" as {config.identity!r}" if config.identity else ""
        eps = ", ".join(config.endpoints()) or "no endpoint"
        within = f" within {config.connect_timeout:g} s" if config.connect_timeout else ""
        detail = str(exc).split(" at /")[0].strip()
        super().__init__(
            f"could not join {eps}{who}{within}: refused (credentials) or nobody listening: "
            f"{detail}"
        )


Raw = failover.Item  # a sample as a zenoh callback queues it
NUDGE: Raw = ("", None, 0.0, None)  # queued by Bus.nudge: wakes a waiting node, carries nothing


class Shared(Protocol):
    """What a bus hears some keys through instead of its own session (:mod:`cams.net.fanout`)."""

    def serves(self, key_expr: str) -> bool: ...  # noqa: D102 (see Fanout)
    def attach(self, inbox: collections.deque[Any]) -> None: ...  # noqa: D102
    def detach(self, inbox: collections.deque[Any]) -> None: ...  # noqa: D102


class _Ringing(queue.SimpleQueue):  # type: ignore[type-arg]
    """A bus's inbound queue that rings a bell at each put: a host waits on one bell."""

    def __init__(self, bell: threading.Event):
        self.bell = bell

    def put(self, item: Any, block: bool = True, timeout: float | None = None) -> None:
        super().put(item)
        self.bell.set()


@dataclass(slots=True)
class Inbound:
    """One received bus sample, decoded: its key, kind, id, message and receive time."""

    key: str
    kind: str
    ident: str | None
    message: Message | None  # None for liveliness changes
    received: float  # wall clock, seconds since the epoch
    alive: bool | None = None  # liveliness: True = token appeared, False = it went away
    sound: bool = False  # its sense checked once for a host's robots (Sense.vouch)


@dataclass
class Counters:
    """Message counts of one process, reported in the summary."""

    sent: int = 0
    received: int = 0
    dropped_malformed: int = 0
    dropped_unauthorized: int = 0  # well-formed, but the sender may not say it
    warned: set[tuple[str, str]] = field(default_factory=set)


class Bus:
    """One zenoh session with CAMS keys, an inbound queue and message counters.

    With ``senders``, every decoded message must pass :class:`SenderCheck`;
    what fails is dropped and counted as unauthorized. With ``fanout`` (a robot
    of a ``cams host``), the keys the fan-out serves are heard through it, decoded
    once for the whole host, and only the others on this session. With ``bell``,
    whatever comes sets it (a host's loop waits on it for all its robots' buses).
    """

    def __init__(
        self,
        keys: Keys,
        config: BusConfig,
        senders: SenderCheck | None = None,
        fanout: Shared | None = None,
        bell: threading.Event | None = None,
    ):
        self.keys = keys
        self.config = config
        self.senders = senders
        self.counters = Counters()
        self._queue: queue.SimpleQueue[Raw] = (
            queue.SimpleQueue() if bell is None else _Ringing(bell)
        )
        self._fanout = fanout
        # what the fan-out decoded for this bus (Inbound), and a sample wait() took (Raw)
        self._batch: collections.deque[Raw | Inbound] = collections.deque()
        if config.connect:  # the one place a process may wait on the network: say where
            limit = config.connect_timeout
            log.info(
                "joining %s as zenoh %s (%s)",
                ", ".join(config.connect),
                config.mode,
                f"giving up after {limit:g} s" if limit else "waiting without a time limit",
            )
        try:
            self._session = zenoh.open(config.to_zenoh())
        except zenoh.ZError as exc:
            raise BusRefused(config, exc) from None
        self._relink = failover.Relink() if config.failover else None
        self._publishers: dict[str, Any] = {}
        self._declared: list[Any] = []
        self._kinds: dict[str, tuple[str, str | None, Callable[[bytes], Message]]] = {}

    @property
    def session(self) -> zenoh.Session:
        """The zenoh session itself, for tools that need raw zenoh (benchmarks)."""
        return self._session

    # -- sending -----------------------------------------------------------------------
    def put(self, key: str, message: Message) -> None:
        """Encode and publish ``message`` on ``key`` (reliable, blocking on congestion)."""
        self.put_raw(key, messages.encode(message))

    def put_raw(self, key: str, payload: bytes) -> None:
        """Publish bytes as they are (the recorder's replay and the garbage tests use it)."""
        self.declare(key).put(payload)
        self.counters.sent += 1

    def declare(self, key: str) -> Any:
        """The publisher of ``key``, declared now if it was not.

        A node declares its own keys before it joins, so that no tick pays for it.
        """
        pub = self._publishers.get(key)
        if pub is None:
            pub = (
                failover.publisher(self._session, key, PUBLISH_QOS)
                if self.config.failover
                else self._session.declare_publisher(key, **PUBLISH_QOS)
            )
            self._publishers[key] = pub
        return pub

    def show(self, key: str, message: Message) -> None:
        """Publish to watchers, best effort: to other sessions only (not this one's recorder).

        A congested watcher's link drops the sample rather than stall the publisher.
        Not counted as sent: how many go depends on wall time, and a seeded run's
        message counts do not.
        """
        pub = self._publishers.get(key)
        if pub is None:
            pub = self._publishers[key] = self._session.declare_publisher(
                key,
                congestion_control=zenoh.CongestionControl.DROP,
                allowed_destination=zenoh.Locality.REMOTE,
            )
        pub.put(messages.encode(message))

    def token(self, key: str) -> None:
        """Declare a liveliness token held until the session closes."""
        self._declared.append(self._session.liveliness().declare_token(key))

    # -- receiving ---------------------------------------------------------------------
    def subscribe(self, key_expr: str) -> None:
        """Queue every sample whose key matches ``key_expr``."""
        if self._fanout is not None and self._fanout.serves(key_expr):
            self._fanout.attach(self._batch)
            return
        put, now = self._queue.put, time.time

        def enqueue(sample: zenoh.Sample) -> None:
            put((str(sample.key_expr), sample.payload.to_bytes(), now(), None))

        self._declared.append(
            failover.subscriber(self._session, key_expr, enqueue)
            if self.config.failover
            else self._session.declare_subscriber(key_expr, enqueue)
        )

    def watch_liveliness(self, key_expr: str) -> None:
        """Queue appearance and loss of liveliness tokens, those present now included."""
        put, now, appeared = self._queue.put, time.time, zenoh.SampleKind.PUT

        def enqueue(sample: zenoh.Sample) -> None:
            put((str(sample.key_expr), None, now(), sample.kind == appeared))

        self._declared.append(
            self._session.liveliness().declare_subscriber(key_expr, enqueue, history=True)
        )

    def raw(self, timeout: float | None = None) -> Raw:
        """The next queued sample undecoded; raises queue.Empty after ``timeout``."""
        item = self._next(timeout)
        assert not isinstance(item, Inbound), "a bus with a fan-out is only polled"
        return item

    def _next(self, timeout: float | None) -> Raw | Inbound:
        if self._batch:
            return self._batch.popleft()
        if self._relink is not None:
            return self._relink.take(self._queue, timeout)
        if timeout is not None and timeout <= 0:
            return self._queue.get_nowait()
        return self._queue.get(timeout=timeout)

    def nudge(self) -> None:
        """Wake whoever waits on this bus, with nothing to read: a driver's fresh reading."""
        self._queue.put(NUDGE)

    def pending(self) -> bool:
        """Whether anything is queued that has not been polled yet."""
        return bool(self._batch) or not self._queue.empty()

    def wait(self, timeout: float | None = None) -> None:
        """Block until something is queued or ``timeout`` passes; what came stays queued."""
        if not self._batch:
            try:
                self._batch.appendleft(self._next(timeout))
            except queue.Empty:
                pass

    def decode(self, item: Raw | Inbound) -> Inbound | None:
        """Decode a queued sample; a malformed or foreign one is counted and dropped (None).

        One the fan-out decoded already is only counted.
        """
        if isinstance(item, Inbound):
            self.counters.received += 1
            return item
        if item is NUDGE:
            return None
        key, payload, received, alive = item
        known = self._kinds.get(key)
        if known is None:
            known = self._classify(key)
            if known is None:
                return None
        kind, ident, decode = known
        if payload is None:
            return Inbound(key, kind, ident, None, received, alive)
        self.counters.received += 1
        try:
            message = decode(payload)
        except MalformedMessage as exc:
            self.drop(key, str(exc))
            return None
        why = self.senders and self.senders.refusal(key, kind, ident, message)
        if why:
            self.refuse(key, why)
            return None
        return Inbound(key, kind, ident, message, received)

    def _classify(self, key: str) -> tuple[str, str | None, Callable[[bytes], Message]] | None:
        """Memoise a key's kind, id and decoder; a foreign key is dropped (None)."""
        try:
            kind, ident = self.keys.kind_of(key)
        except ValueError as exc:
            self.drop(key, str(exc))
            return None
        # a payload on a key without a message type (alive) is malformed: decode says so
        decode = (
            messages.decoder(kind)
            if kind in messages.TYPES
            else functools.partial(messages.decode, kind)
        )
        known = self._kinds[key] = (kind, ident, decode)
        return known

    def poll(self, timeout: float | None = None) -> Inbound | None:
        """The next valid inbound sample, or None when nothing valid came within ``timeout``."""
        try:
            inbound = self.decode(self._next(timeout))
        except queue.Empty:
            return None
        if inbound is not None:
            return inbound
        deadline = None if timeout is None else time.monotonic() + timeout
        while True:  # only after a drop: keep waiting for the rest of the timeout
            left = None if deadline is None else max(deadline - time.monotonic(), 0.0)
            try:
                inbound = self.decode(self._next(left))
            except queue.Empty:
                return None
            if inbound is not None:
                return inbound

    def drain(self) -> Iterator[Inbound]:
        """Every valid sample queued now, without waiting."""
        while (inbound := self.poll(0.0)) is not None:
            yield inbound

    def drop(self, key: str, why: str) -> None:
        """Count a malformed or nonsensical message; log it only the first time per key."""
        self.counters.dropped_malformed += 1
        self._warn_once(key, "a malformed", why)

    def refuse(self, key: str, why: str) -> None:
        """Drop a message its sender may not send: count it, log once per key."""
        self.counters.dropped_unauthorized += 1
        self._warn_once(key, "an unauthorized", why)

    def _warn_once(self, key: str, what: str, why: str) -> None:
        if (what, key) not in self.counters.warned:  # once per sender key, never a flood
            self.counters.warned.add((what, key))
            log.warning(
                "dropped %s message on %s: %s (further drops there are only counted)",
                what,
                key,
                why,
            )

    def close(self) -> None:
        """Undeclare everything and close the session (liveliness tokens go away)."""
        if self._fanout is not None:
            self._fanout.detach(self._batch)
        for entity in reversed(self._declared + list(self._publishers.values())):
            try:
                entity.undeclare()
            except zenoh.ZError:  # already gone with a closing session
                pass
        self._declared.clear()
        self._publishers.clear()
        if not self._session.is_closed():
            self._session.close()  # type: ignore[no-untyped-call]  # zenoh ships no stub

    def __enter__(self) -> Bus:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
