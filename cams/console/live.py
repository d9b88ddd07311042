"""The console on a running mission: the bus's samples in, frames out, commands sent.

Its subscribers (mission control's ``view``, the robots' ``event`` and ``plan``,
``control/*`` and liveliness) are zenoh callbacks that only enqueue the sample on the
server's event loop, where it is decoded, checked as mission control checks its
senders, and taken in by the :class:`cams.console.board.Board`; each View sends every
page a frame (ten a wall second: mission control's pace). It hears no robot's
``state``: the View carries what the page draws, so the console costs the run one
subscriber to one key, not the routing of every state.

Commands go out on the console's own bus (joined as the operator), one at a time on
a worker thread, through :mod:`cams.console.orders`; nothing else polls that bus.
"""

from __future__ import annotations

import asyncio
import signal
import sys
import threading
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import zenoh

from cams.cli.common import EXIT_INTERRUPTED, EXIT_OK
from cams.config.mission import Mission
from cams.console.board import Board
from cams.console.forms import templates
from cams.console.orders import SAID, Refused, carry_out, check
from cams.console.server import ConsoleServer
from cams.console.site import site
from cams.net import failover, messages
from cams.net.bus import Bus, BusConfig, Keys
from cams.net.messages import Control, Event, Plan, View
from cams.net.senders import SenderCheck
from cams.runtime.orders import ANSWERED

KINDS = ("view", "event", "plan", "control")  # what the console hears (and liveliness)
END_GRACE = 1.0  # wall seconds the page is served after control/end, for its last frame


class LiveSource:
    """A running mission as the console's :class:`cams.console.server.Source`."""

    def __init__(self, mission: Mission, bus: Bus, server: ConsoleServer):
        self.mission, self.bus, self.server = mission, bus, server
        self.board = Board(mission)
        self.site = site(mission) | {"templates": templates(mission)}
        self.senders = SenderCheck(r.id for r in mission.robots)
        self.ended = threading.Event()  # control/end came: the mission is over
        self.malformed = 0
        self._worker = ThreadPoolExecutor(1, thread_name_prefix="console-orders")
        self._subs: list[Any] = []

    def subscribe(self) -> None:
        """Declare the console's subscribers (after the server started: they call into it)."""
        k, session = self.bus.keys, self.bus.session
        for kind in KINDS:
            key = getattr(k, kind)()
            handler = self._enqueue
            self._subs.append(
                failover.subscriber(session, key, handler)
                if self.bus.config.failover
                else session.declare_subscriber(key, handler)
            )
        put = zenoh.SampleKind.PUT
        self._subs.append(
            session.liveliness().declare_subscriber(
                k.alive(),
                lambda s: self.server.call(lambda: self._alive(str(s.key_expr), s.kind == put)),
                history=True,
            )
        )

    def _enqueue(self, sample: zenoh.Sample) -> None:
        """A zenoh callback: hand the sample to the server's loop, nothing more."""
        key, payload, wall = str(sample.key_expr), sample.payload.to_bytes(), time.time()
        self.server.call(lambda: self._take(key, payload, wall))

    def _alive(self, key: str, alive: bool) -> None:
        try:
            kind, ident = self.bus.keys.kind_of(key)
        except ValueError:
            return
        if kind == "alive" and ident is not None:
            self.board.alive(ident, alive)

    def _take(self, key: str, payload: bytes, wall: float) -> None:
        """Decode one sample on the server's loop and show it."""
        try:
            kind, ident = self.bus.keys.kind_of(key)
            msg = messages.decode(kind, payload)
        except (ValueError, messages.MalformedMessage):
            self.malformed += 1  # mission control counts and logs it; the page shows nothing
            return
        if self.senders.refusal(key, kind, ident, msg):
            return  # from a sender that may not say it: mission control drops it too
        b = self.board
        if isinstance(msg, View):
            b.view(msg)
            self.server.broadcast({"type": "frame", "wall": wall, **b.frame()}, b.log_since)
        elif isinstance(msg, Event):
            b.event(msg)
        elif isinstance(msg, Plan):
            b.plan(msg)
        elif isinstance(msg, Control) and ident is not None:
            b.control(ident, msg)
            if ident == "end":  # the last frame says so, to every page, drawn or not
                frame = {"type": "frame", "wall": wall, **b.frame()}
                self.server.broadcast(frame, b.log_since, every=True)
                self.ended.set()

    # -- the server's side -------------------------------------------------------------
    def greeting(self) -> list[dict[str, Any]]:
        """The site, the newest frame and the whole event log, for a page that connects."""
        b = self.board
        return [
            {"type": "site", "live": True, "verbs": [*SAID, *ANSWERED], **self.site},
            {"type": "frame", "wall": time.time(), **b.frame(), "log": list(b.log), "seen": b.seq},
        ]

    async def request(self, msg: dict[str, Any]) -> dict[str, Any]:
        """A keyed command from a page: checked, then sent on the worker thread."""
        if msg.get("type") != "command":
            return {"ok": False, "reason": f"type: expected 'command', found {msg.get('type')!r}"}
        try:
            args = check(msg, self.mission)
        except Refused as exc:
            return self._said(msg, {"ok": False, "reason": f"refused: {exc}"})
        loop = asyncio.get_running_loop()
        answer = await loop.run_in_executor(self._worker, carry_out, self.bus, args, self.mission)
        return self._said(msg, answer)

    def _said(self, msg: dict[str, Any], answer: dict[str, Any]) -> dict[str, Any]:
        """Log the command's outcome, as the page shows it."""
        what = " ".join(str(msg.get(k)) for k in ("verb", "robot", "task") if msg.get(k))
        self.board.note(self.board.t, "answer", f"console: {what or 'command'}: {answer['reason']}")
        return answer

    def refused(self, msg: dict[str, Any]) -> None:
        """A command without the key: logged, not sent."""
        self._said(msg, {"reason": "refused: no token"})

    def close(self) -> None:
        """Undeclare the subscribers and let the worker finish."""
        for sub in self._subs:
            try:
                sub.undeclare()
            except zenoh.ZError:
                pass  # the session closed first
        self._subs.clear()
        self._worker.shutdown(wait=True, cancel_futures=True)


def serve(
    mission: Mission,
    config: BusConfig,
    where: tuple[str, int],
    key: str,
    say: Callable[[str], None],
) -> int:
    """Join the bus, serve the console, ``say`` its address; until control/end (0) or a signal.

    Raises:
        BusRefused: the bus would not have us.
        OSError: the page's address cannot be listened on.
    """
    stop = threading.Event()
    old = signal.signal(signal.SIGTERM, lambda *_: stop.set())
    server = ConsoleServer(*where, key)
    try:
        with Bus(Keys(mission.id), config) as bus:
            source = LiveSource(mission, bus, server)
            server.start(source)
            try:
                source.subscribe()
                say(server.url)
                sys.stdout.flush()
                while not stop.is_set() and not source.ended.wait(0.5):
                    pass
                if source.ended.is_set():
                    stop.wait(END_GRACE)  # the pages get the last frame and the end
            finally:
                source.close()
                server.stop()
    except KeyboardInterrupt:
        return EXIT_INTERRUPTED
    finally:
        signal.signal(signal.SIGTERM, old)
    return EXIT_OK
