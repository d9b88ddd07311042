"""The console's HTTP and WebSocket server (aiohttp), on a thread and event loop of its own.

It serves the page from the package (``static/``) and one WebSocket, ``/ws``, on which
the page gets everything it shows and sends its commands. Safe by default:

* it listens on 127.0.0.1 unless told otherwise;
* a command counts only with the key: the token printed at start (as Jupyter's), or
  with ``--secure`` the operator's password; nothing else needs it, and the page takes
  it from the URL's fragment (``#token=``), which a browser never sends to a server;
* commands come only over the WebSocket, whose handshake must come from the page's own
  origin (a cross-site page can neither send one nor read what the console shows); no
  HTTP request changes anything;
* it serves only the page's own files (a fixed list), never a file named by a request;
* listening on a loopback address, it answers only requests for a loopback name
  (``127.0.0.1``, ``localhost``, ``[::1]``): a site whose name was made to point at
  127.0.0.1 (DNS rebinding) gets a 403, not the page.
"""

from __future__ import annotations

import asyncio
import hmac
import json
import socket
import threading
from collections.abc import Awaitable, Callable
from importlib import resources
from typing import Any, Protocol
from urllib.parse import urlsplit

from aiohttp import WSMsgType, web

STATIC = {  # the page's files: name -> content type
    "index.html": "text/html; charset=utf-8",
    "console.js": "text/javascript; charset=utf-8",
    "console.css": "text/css; charset=utf-8",
}
HEADERS = {
    "Content-Security-Policy": "default-src 'self'; img-src 'self' data:; "
    "connect-src 'self'; frame-ancestors 'none'",
    "X-Frame-Options": "DENY",
    "Referrer-Policy": "no-referrer",
    "Cache-Control": "no-store",
    "X-Content-Type-Options": "nosniff",
}
MAX_MESSAGE = 2_000_000  # bytes of one message from a page (an add's [[tasks]] fit)
LOOPBACK = ("127.0.0.1", "localhost", "::1")
NO_KEY = "refused: a command needs the console's token (the URL it printed at start)"
ACK = '{"type":"ack"}'  # a page's word that it drew the last frame


class Source(Protocol):
    """What the server shows: a running mission (:mod:`.live`) or a recording (:mod:`.replay`)."""

    def greeting(self) -> list[dict[str, Any]]:
        """The messages a page gets first: the site, then everything up to now."""

    async def request(self, msg: dict[str, Any]) -> dict[str, Any]:
        """The answer to one of the page's requests (a command, a seek)."""


class Client:
    """One page: its WebSocket, the last event line it has, and whether it drew the last frame.

    A page acknowledges each frame once it has drawn it (:data:`ACK`); until then it gets
    no other, so a slow browser (a loaded machine, a phone) gets fewer frames, each the
    newest, instead of a queue that grows: a reply never waits behind old frames. The
    event lines travel with the frames, so a skipped frame loses none.
    """

    def __init__(self, ws: web.WebSocketResponse, seen: int):
        self.ws = ws
        self.seen = seen
        self.busy = True  # a frame is on its way or being drawn (the greeting's first)
        self.had = 0  # the number of the newest frame it was sent


class ConsoleServer:
    """The server; :meth:`start` it, :meth:`publish` frames from any thread, :meth:`stop` it.

    Args:
        host, port: where to listen (port 0: any free one; :attr:`port` says which).
        key: what a command must carry (the token, or the operator's password).
    """

    def __init__(self, host: str, port: int, key: str):
        self.host, self.port, self.key = host, port, key
        self.source: Source | None = None
        self.clients: set[Client] = set()
        self.loop = asyncio.new_event_loop()
        self._thread = threading.Thread(target=self._run, name="console-http", daemon=True)
        self._up = threading.Event()
        self._failed: BaseException | None = None
        self._runner: web.AppRunner | None = None
        #: the newest frame: (its number, the frame, the source's event lines after line n)
        self._latest: tuple[int, dict[str, Any], Callable[[int], list[Any]]] | None = None

    @property
    def url(self) -> str:
        """The page's address (without the key)."""
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"http://{host}:{self.port}/"

    def start(self, source: Source) -> None:
        """Serve ``source``; raises OSError when the address cannot be listened on."""
        self.source = source
        self._thread.start()
        self._up.wait()
        if self._failed is not None:
            self._thread.join()
            raise self._failed

    def _run(self) -> None:
        asyncio.set_event_loop(self.loop)
        try:
            self.loop.run_until_complete(self._serve())
        except BaseException as exc:  # noqa: BLE001 (handed to start's caller)
            self._failed = exc
            self._up.set()
            return
        self._up.set()
        self.loop.run_forever()
        self.loop.run_until_complete(self._shut())
        self.loop.close()

    async def _serve(self) -> None:
        app = web.Application(client_max_size=MAX_MESSAGE, middlewares=[self._named])
        app.router.add_get("/", self._file)
        app.router.add_get("/ws", self._socket)
        app.router.add_get("/{name}", self._file)
        self._runner = web.AppRunner(app, access_log=None)
        await self._runner.setup()
        family = socket.AF_INET6 if ":" in self.host else socket.AF_INET
        sock = socket.create_server((self.host, self.port), family=family)
        self.port = sock.getsockname()[1]
        await web.SockSite(self._runner, sock).start()

    @web.middleware
    async def _named(self, request: web.Request, handler: Any) -> web.StreamResponse:
        """On loopback, only requests for a loopback name (no DNS rebinding)."""
        name = urlsplit("//" + (request.host or "")).hostname
        if self.host in LOOPBACK and name not in LOOPBACK:
            raise web.HTTPForbidden(text=f"host {request.host!r}: this console answers 127.0.0.1")
        return await handler(request)

    async def _shut(self) -> None:
        for c in list(self.clients):
            await c.ws.close()
        if self._runner is not None:
            await self._runner.cleanup()

    async def _file(self, request: web.Request) -> web.StreamResponse:
        name = request.match_info.get("name", "index.html")
        kind = STATIC.get(name)
        if kind is None:
            raise web.HTTPNotFound(text=f"no {name!r} here: the console serves its page only")
        body = (resources.files("cams.console") / "static" / name).read_bytes()
        return web.Response(body=body, headers={**HEADERS, "Content-Type": kind})

    async def _socket(self, request: web.Request) -> web.StreamResponse:
        origin = request.headers.get("Origin")
        if origin is not None and urlsplit(origin).netloc != request.host:
            raise web.HTTPForbidden(text=f"origin {origin!r} is not this console's")
        ws = web.WebSocketResponse(max_msg_size=MAX_MESSAGE)
        await ws.prepare(request)
        assert self.source is not None
        greeting = self.source.greeting()
        client = Client(ws, max((g.get("seen", 0) for g in greeting), default=0))
        for message in greeting:
            await ws.send_str(json.dumps(message))
        self.clients.add(client)
        try:
            async for got in ws:
                if got.type != WSMsgType.TEXT:
                    continue
                if got.data == ACK:
                    client.busy = False  # it drew the last frame: the next may go, now
                    if self._latest is not None and self._latest[0] > client.had:
                        self._post(client, *self._latest)
                    continue
                asyncio.create_task(self._answer(ws, got.data))
        finally:
            self.clients.discard(client)
        return ws

    async def _answer(self, ws: web.WebSocketResponse, text: str) -> None:
        """One message from a page: a command (with the key) or a request; its answer."""
        try:
            msg = json.loads(text)
            if not isinstance(msg, dict):
                raise ValueError("expected a JSON object")
        except ValueError as exc:
            await ws.send_str(json.dumps({"type": "reply", "ok": False, "reason": f"{exc}"}))
            return
        ref = msg.get("id")
        assert self.source is not None
        if msg.get("type") == "command" and not self.keyed(msg.get("token")):
            answer: dict[str, Any] = {"ok": False, "reason": NO_KEY}
            self.refused(msg)
        else:
            answer = await self.source.request(msg)
        if not ws.closed:
            await ws.send_str(json.dumps({"type": "reply", "id": ref, **answer}))

    def keyed(self, token: Any) -> bool:
        """Whether ``token`` is the console's key (compared in constant time)."""
        return isinstance(token, str) and hmac.compare_digest(token.encode(), self.key.encode())

    def refused(self, msg: dict[str, Any]) -> None:
        """Tell the source a command came without the key (its log says so)."""
        note = getattr(self.source, "refused", None)
        if note is not None:
            note(msg)

    # -- from other threads ------------------------------------------------------------
    def call(self, fn: Callable[[], Awaitable[None] | None]) -> None:
        """Run ``fn`` on the server's loop (a zenoh callback's only work: it enqueues)."""
        if not self.loop.is_closed():
            self.loop.call_soon_threadsafe(fn)

    def broadcast(
        self,
        frame: dict[str, Any],
        lines: Callable[[int], list[Any]],
        every: bool = False,
    ) -> None:
        """Send ``frame`` to every page that drew the last (``every``: to all), with its new lines.

        On the server's loop (called there by the source).
        """
        n = self._latest[0] + 1 if self._latest is not None else 1
        self._latest = (n, frame, lines)  # a page that is drawing gets it when it is done
        for c in list(self.clients):
            if (c.busy and not every) or c.ws.closed:
                continue
            self._post(c, n, frame, lines)

    def _post(
        self, c: Client, n: int, frame: dict[str, Any], lines: Callable[[int], list[Any]]
    ) -> None:
        """Send frame ``n`` with the event lines the page has not had."""
        new = lines(c.seen)
        c.busy, c.had, c.seen = True, n, new[-1]["n"] if new else c.seen  # busy until drawn
        asyncio.create_task(self._send(c, {**frame, "log": new}))

    async def _send(self, c: Client, message: dict[str, Any]) -> None:
        try:
            await c.ws.send_str(json.dumps(message))
        except (ConnectionError, RuntimeError):
            self.clients.discard(c)

    def stop(self) -> None:
        """Close every page's socket and stop serving (once)."""
        if self._thread.is_alive():
            self.loop.call_soon_threadsafe(self.loop.stop)
            self._thread.join(10.0)
