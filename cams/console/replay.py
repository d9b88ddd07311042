"""The console on a recording (``cams replay RUN --console``): the same page, on a time slider.

The recording holds no View (control sends those to watchers only), so the frames
are rebuilt as mission control built its views: each robot's newest state in a
:class:`cams.runtime.ledger.RobotEntry`, the tasks in a
:class:`cams.runtime.ledger.TaskLedger` fed the recorded activities, progress,
states and cancels in their order, and :meth:`cams.runtime.orders.Orders.view` over
both. One frame is kept every :func:`step` simulated seconds (at most
:data:`FRAMES`); the page asks for the one its slider points at. No command is sent:
the page shows no command buttons, and the server refuses any.
"""

from __future__ import annotations

import heapq
import math
import secrets
import signal
import threading
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

from cams.cli.common import EXIT_INTERRUPTED, EXIT_OK
from cams.console.board import Board
from cams.console.server import ConsoleServer
from cams.console.site import site
from cams.net.messages import Activity, Control, Event, Plan, Progress, State
from cams.runtime.ledger import RobotEntry, TaskLedger
from cams.runtime.orders import Orders
from cams.tools.run import Run, load_run

FRAMES = 3000  # frames kept at most, whatever the recording's length
LOG_SENT = 300  # event lines a seek sends (the newest up to the frame)


class _Books(Orders):
    """What mission control knew at a moment of the recording: enough for its view."""

    def __init__(self, run: Run):
        self.t = 0.0
        self.ledger = TaskLedger(run.mission)
        self.robots = {r.id: RobotEntry(r.id) for r in run.mission.robots}


def step(run: Run) -> float:
    """Simulated seconds between two frames: whole ticks, at most FRAMES of them."""
    tick = run.mission.file.mission.tick
    end = max((s[-1].t for s in run.states.values() if s), default=0.0)
    return tick * max(1, math.ceil(end / tick / FRAMES))


def _timeline(run: Run) -> Iterator[tuple[float, int, Any]]:
    """Every recorded message the page shows, in simulated time (recorded order within)."""
    lists: list[list[tuple[float, int, Any]]] = [
        [(m.t, i, m) for i, m in enumerate(run.team)],
        [(t, i, (ident, c)) for i, (t, ident, c) in enumerate(run.controls)],
        [(t, i, (ident, alive)) for i, (t, ident, alive) in enumerate(run.tokens)],
        [(e.t, i, e) for i, e in enumerate(run.events)],
        *[[(p.t, i, p) for i, p in enumerate(ps)] for ps in run.plans.values()],
        *[[(s.t, i, s) for i, s in enumerate(ss)] for ss in run.states.values()],
    ]
    yield from heapq.merge(*lists, key=lambda x: (x[0], x[1]))


class ReplaySource:
    """A recording as the console's :class:`cams.console.server.Source`: frames by index."""

    def __init__(self, run: Run):
        self.run = run
        self.site = site(run.mission)
        self.step = step(run)
        self.times: list[float] = []
        self.frames: list[dict[str, Any]] = []
        self.seqs: list[int] = []  # the last event line of each frame
        self.lines: list[dict[str, Any]] = []
        self._build()

    def _build(self) -> None:
        books, board = _Books(self.run), Board(self.run.mission, clock=lambda: 0.0)
        board.log = type(board.log)()  # every line of the recording, for the slider
        due = 0.0
        for t, _, item in _timeline(self.run):
            while t > due + 1e-9:
                self._frame(due, books, board)
                due += self.step
            self._take(item, books, board)
        self._frame(due, books, board)
        self.lines = list(board.log)

    def _take(self, item: Any, books: _Books, board: Board) -> None:
        if isinstance(item, Activity | Progress):
            books.ledger.take(item)
        elif isinstance(item, State):
            entry = books.robots.get(item.robot)
            if entry is not None:
                entry.update(item)
                books.ledger.held(item)
        elif isinstance(item, Event):
            board.event(item)
            if (entry := books.robots.get(item.robot)) is not None:
                entry.heard(item)
        elif isinstance(item, Plan):
            board.plan(item)
        elif isinstance(item[1], Control):
            command, c = item
            board.control(command, c)
            if command == "cancel":
                books.ledger.cancel(c.task, c.reason)
        else:
            board.alive(*item)

    def _frame(self, t: float, books: _Books, board: Board) -> None:
        books.t = t
        board.view(books.view())
        self.times.append(round(t, 3))
        self.frames.append({"type": "frame", **board.frame()})
        self.seqs.append(board.seq)

    # -- the server's side -------------------------------------------------------------
    def greeting(self) -> list[dict[str, Any]]:
        """The site, the timeline, and the first frame."""
        return [
            {"type": "site", "live": False, "verbs": [], **self.site},
            {"type": "timeline", "times": self.times, "step": self.step},
            self.at(0),
        ]

    def at(self, i: int) -> dict[str, Any]:
        """Frame ``i`` with the newest event lines up to it."""
        i = min(max(0, i), len(self.frames) - 1)
        lines = [line for line in self.lines if line["n"] <= self.seqs[i]]
        return {**self.frames[i], "log": lines[-LOG_SENT:], "replace": True}

    async def request(self, msg: dict[str, Any]) -> dict[str, Any]:
        """A seek (``frame``: the slider's index); commands are refused on a recording."""
        if msg.get("type") != "seek" or not isinstance(msg.get("frame"), int):
            return {"ok": False, "reason": "refused: a recording takes no command"}
        return {"ok": True, "reason": "", "frame": self.at(msg["frame"])}


def serve_replay(run_dir: Path, where: tuple[str, int], say: Callable[[str], None]) -> int:
    """Serve a recording's console until Ctrl-C or SIGTERM; ``say`` its address.

    Raises:
        ReportError: not a run directory (the message says why).
        OSError: the page's address cannot be listened on.
    """
    source = ReplaySource(load_run(run_dir))
    server = ConsoleServer(*where, secrets.token_urlsafe(24))  # a key nobody is told
    stop = threading.Event()
    old = signal.signal(signal.SIGTERM, lambda *_: stop.set())
    server.start(source)
    try:
        say(server.url)
        while not stop.wait(0.5):
            pass
    except KeyboardInterrupt:
        return EXIT_INTERRUPTED
    finally:
        server.stop()
        signal.signal(signal.SIGTERM, old)
    return EXIT_OK
