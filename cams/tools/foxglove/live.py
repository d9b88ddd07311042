"""The live Foxglove WebSocket server of ``cams run --foxglove``, fed from the bus.

It runs in the launcher's process (or ``cams replay``'s, or ``cams foxglove``'s
beside ``cams control``), never in a robot or in mission control, so a viewer
cannot slow the team. Its subscribers use zenoh FIFO channels, so no Python runs
per sample on zenoh's threads; :meth:`FoxgloveLive.refresh`, called by the
launcher's loop, drains them, keeps every pose for the driven tracks and sends
each robot's newest pose once per refresh. The terrain and the site are sent
again whenever a viewer subscribes to them, so one that connects late sees them.
"""

from __future__ import annotations

import contextlib
import math
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import foxglove
import zenoh
from foxglove.websocket import ServerListener

from cams.config.mission import Mission
from cams.net.bus import Bus, Inbound, Keys
from cams.net.record import paced
from cams.tools.foxglove.channels import SceneWriter
from cams.tools.foxglove.export import decode
from cams.tools.run import ReportError

DEFAULT_PORT = 8765  # Foxglove's own default
STATIC = ("/terrain", "/site")
KINDS = ("state", "activity", "plan", "event", "progress", "obstacles", "control")
PERIOD = 0.1  # wall seconds between two drains of the subscribers
BACKLOG = 100_000  # samples a FIFO holds between two refreshes (about 40 s of quickstart at max)


class _Listener(ServerListener):
    """Notes, on the server's thread, that a viewer subscribed to the terrain or the site."""

    def __init__(self) -> None:
        self.resend = threading.Event()

    def on_subscribe(self, client: Any, channel: Any) -> None:  # noqa: D102 (the SDK's)
        if channel.topic in STATIC:
            self.resend.set()


class FoxgloveLive:
    """A Foxglove WebSocket server showing one mission.

    Args:
        mission: the mission being run.
        host, port: where to listen (port 0: any free one; :attr:`port` says which).
        every_state: send a pose per state (replay), or only each robot's newest per refresh.

    Raises:
        ReportError: the server cannot listen there (the message says why).
    """

    def __init__(
        self,
        mission: Mission,
        host: str = "127.0.0.1",
        port: int = DEFAULT_PORT,
        *,
        every_state: bool = False,
    ):
        self.mission = mission
        self.context = foxglove.Context()
        self._listener = _Listener()
        self.writer = SceneWriter(mission, self.context, every_state=every_state)
        try:
            self.server = foxglove.start_server(
                name=f"cams {mission.id}",
                host=host,
                port=port,
                context=self.context,
                server_listener=self._listener,
            )
        except RuntimeError as exc:
            raise ReportError(f"--foxglove {host}:{port}: {exc}") from None
        self.host, self.port = host, self.server.port
        self.writer.static(0.0)
        self._subs: list[Any] = []
        self._bus: Bus | None = None
        self._closed = False
        self._failed = False  # a step of the view failed (said once)
        self._drained_at = -math.inf  # wall time of the last refresh

    @property
    def url(self) -> str:
        """The address a Foxglove client opens."""
        return f"ws://{self.host}:{self.port}"

    def subscribe(self, bus: Bus) -> None:
        """Declare FIFO subscribers on ``bus`` for every kind of message the view shows."""
        self._bus = bus
        k = bus.keys
        for kind in KINDS:  # every key of that kind: robot/*/state, task/*/progress, ...
            fifo = zenoh.handlers.FifoChannel(BACKLOG)
            self._subs.append(bus.session.declare_subscriber(getattr(k, kind)(), fifo))

    def feed(self, inbound: Inbound | None) -> None:
        """The launcher's polled samples: the view has its own subscribers, so none is needed."""

    def refresh(self, *, force: bool = False) -> bool:
        """Take in every sample that came, publish what changed; whether it did.

        At most every ``PERIOD`` wall seconds unless ``force``: the launcher's loop
        may call it for every clock tick it polls.
        """
        assert self._bus is not None, "subscribe() first"
        now = time.monotonic()
        if not force and now - self._drained_at < PERIOD:
            return False
        self._drained_at = now
        keys = self._bus.keys
        for sub in self._subs:
            while (sample := sub.try_recv()) is not None:
                key = str(sample.key_expr)
                msg = decode(keys, key, sample.payload.to_bytes())
                if msg is not None:  # mission control counts and logs a malformed one
                    self._guarded(self.writer.feed, msg, key.rsplit("/", 1)[-1])
        self._guarded(self.writer.flush, final=force)  # forced: the last drain
        self._resend_static()
        return True

    def replay(self, run_dir: Path, speed: float) -> int:
        """Publish a recording at ``speed`` times its recorded pace (``cams replay``); the count."""
        keys = Keys(self.mission.id)
        n = 0
        for key, payload in paced(run_dir, speed):
            msg = decode(keys, key, payload)
            if msg is None:
                continue
            self.writer.feed(msg, key.rsplit("/", 1)[-1])
            n += 1
            self._resend_static()
        self.writer.flush(final=True)
        return n

    def _guarded(self, step: Callable[..., None], *args: Any, **kw: Any) -> None:
        """Run one step of the view; a failure is said once and never stops the mission."""
        try:
            step(*args, **kw)
        except Exception as exc:  # noqa: BLE001 (a viewer must not bring the team down)
            if not self._failed:
                self._failed = True
                print(f"cams: Foxglove view: {type(exc).__name__}: {exc}", file=sys.stderr)

    def _resend_static(self) -> None:
        """The terrain and the site again, if a viewer subscribed to them since the last time."""
        if self._listener.resend.is_set():
            self._listener.resend.clear()
            self.writer.static(self.writer.t)

    def close(self) -> None:
        """Take the last samples, undeclare the subscribers and stop the server (once)."""
        if self._closed:
            return
        self._closed = True
        if self._bus is not None and self._subs:
            with contextlib.suppress(zenoh.ZError):  # the bus closed first: nothing more came
                self.refresh(force=True)
        for sub in self._subs:
            with contextlib.suppress(zenoh.ZError):
                sub.undeclare()
        self._subs.clear()
        self.server.stop()
