"""``cams console``, and the console beside ``cams run --console`` and ``cams replay --console``.

The console is a process of its own (a zenoh session of its own, joined as the
operator): ``cams run --console`` starts ``cams console`` once its own session is on
the bus and prints the address that process prints. See docs/console.md.
"""

from __future__ import annotations

import argparse
import contextlib
import secrets
import socket
import subprocess
import sys
import threading
from pathlib import Path
from typing import IO, TYPE_CHECKING

from cams.cli.common import (
    EXIT_FAILED,
    EXIT_INVALID,
    bus_config,
    command,
    join_timeout_option,
    zenoh_config_option,
)
from cams.cli.foxglove import address
from cams.cli.operate import _mission, mission_options
from cams.net.bus import OPERATOR_ID, BusRefused
from cams.net.credentials import SecurityError, open_dir

if TYPE_CHECKING:
    from cams.config.mission import Mission
    from cams.net.bus import Bus

DEFAULT = "127.0.0.1:8770"  # loopback unless told otherwise
READY = "cams console: "  # the line that gives the page's address starts so
START_TIMEOUT = 60.0  # wall seconds cams run waits for its console to give its address
GRACE = 5.0  # wall seconds a console gets to end by itself


def console_option(p: argparse.ArgumentParser, what: str) -> None:
    """``--console [[HOST:]PORT]``."""
    p.add_argument(
        "--console",
        nargs="?",
        const=address(DEFAULT),
        type=address,
        metavar="[HOST:]PORT",
        help=f"serve the operator's console in the browser: {what} "
        f"(default {DEFAULT}; the URL to open is printed)",
    )


def key_of(secure: Path | None, mission_id: str) -> tuple[str, str]:
    """What commands need, and how the printed address says it.

    Without ``--secure``, a fresh token, in the URL's fragment (as Jupyter's, never
    sent to the server by a browser); with it, the operator's password in DIR.

    Raises:
        SecurityError: DIR is not this mission's, or has no operator.
    """
    if secure is None:
        token = secrets.token_urlsafe(24)
        return token, f"#token={token}"
    sec = open_dir(secure, mission_id)
    password = sec.password_of(OPERATOR_ID)
    return (
        password,
        f" (commands: the operator's password, in {sec.identity(OPERATOR_ID).password})",
    )


def cmd_console(args: argparse.Namespace) -> int:
    """Serve a running mission's console until mission control ends the mission."""
    from cams.console.live import serve

    prog = "cams console"
    args.listen, args.mode, args.multicast = [], None, None  # the bus: a client that connects
    mission = _mission(args, prog)
    if mission is None:
        return EXIT_INVALID
    bus = mission.file.bus
    if not args.connect and not bus.routers and not bus.control and args.zenoh_config is None:
        print(
            f"{prog}: no zenoh endpoint: give --connect EP (mission control's, which cams run "
            f"prints first), --run RUN_DIR, or [bus] routers or control in {mission.path}",
            file=sys.stderr,
        )
        return EXIT_INVALID
    try:
        config = bus_config(args, mission, OPERATOR_ID)
        key, shown = key_of(config.security, mission.id)
    except (ValueError, SecurityError) as exc:
        print(f"{prog}: {exc}", file=sys.stderr)
        return EXIT_INVALID
    try:
        return serve(mission, config, args.http, key, lambda url: print(f"{READY}{url}{shown}"))
    except BusRefused as exc:
        print(f"{prog}: {exc}", file=sys.stderr)
        return EXIT_FAILED
    except OSError as exc:
        host, port = args.http
        print(f"{prog}: --listen {host}:{port}: {exc.strerror or exc}", file=sys.stderr)
        return EXIT_INVALID


def add_console(sub: argparse._SubParsersAction) -> None:
    """Add ``cams console`` to the sub-commands."""
    p = command(
        sub,
        "console",
        help="the operator's console in the browser, joining a running mission by endpoint",
        description="Join a running mission's bus as the operator and serve its console: "
        "a page with the map, the robots, the tasks and the event log, live, and the "
        "operator's commands (stop and release, pause and resume, task cancel, forfeit, "
        "priority and add, mission end) with their answers. Commands need the token "
        "printed at start (or with --secure the operator's password). Ends when mission "
        "control ends the mission.",
    )
    mission_options(p, "--connect")
    p.add_argument(
        "--connect",
        action="append",
        default=[],
        metavar="EP",
        help="zenoh endpoint of mission control or a router, e.g. tcp/10.0.0.1:7500 (repeatable)",
    )
    p.add_argument(
        "--listen",
        dest="http",
        type=address,
        default=address(DEFAULT),
        metavar="[HOST:]PORT",
        help=f"where the page is served (default {DEFAULT}: this machine only)",
    )
    p.add_argument(
        "--secure",
        type=Path,
        metavar="DIR",
        help="join with the operator's credentials from DIR (cams secure init); commands "
        "then need the operator's password instead of a token",
    )
    zenoh_config_option(p)
    join_timeout_option(p, 60.0, "reach an endpoint")
    p.set_defaults(handler=cmd_console, default_mode="client")


class ConsoleChild:
    """``cams console`` beside ``cams run``: started once the launcher's session joined.

    A watcher of the launcher (:class:`cams.runtime.launch.Watcher`): ``subscribe``
    starts it on the same endpoints and credentials and waits for the address it
    prints; its output goes to ``RUN_DIR/logs/console.log``.
    """

    def __init__(self, mission: Mission, where: tuple[str, int], run_dir: Path):
        self.mission, self.where, self.run_dir = mission, where, run_dir
        self.proc: subprocess.Popen[str] | None = None
        self._ready = threading.Event()
        self._said: list[str] = []

    def subscribe(self, bus: Bus) -> None:
        """Start the console on the launcher's endpoints; print its address when it has one."""
        c = bus.config
        host, port = self.where
        argv = [sys.executable, "-m", "cams.cli", "console", "--mission", str(self.mission.path)]
        argv += [a for ep in c.connect for a in ("--connect", ep)] + ["--listen", f"{host}:{port}"]
        argv += ["--secure", str(c.security)] if c.security is not None else []
        argv += ["--zenoh-config", str(c.zenoh_config)] if c.zenoh_config is not None else []
        logs = self.run_dir / "logs"
        logs.mkdir(parents=True, exist_ok=True)
        self.proc = subprocess.Popen(
            argv,
            stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
        )
        assert self.proc.stdout is not None
        log = open(logs / "console.log", "w")  # noqa: SIM115 (the reader thread closes it)
        threading.Thread(
            target=self._read, args=(self.proc.stdout, log), name="console-log", daemon=True
        ).start()
        self._ready.wait(START_TIMEOUT)
        said = next((line for line in self._said if line.startswith(READY)), None)
        if said is not None:
            print(f"cams run: console on {said.removeprefix(READY)}", flush=True)
        else:
            tail = "".join(f"\n    | {line}" for line in self._said[-8:])
            print(f"cams run: the console did not start; its log {log.name}:{tail}", flush=True)

    def _read(self, out: IO[str], log: IO[str]) -> None:
        """Copy the console's output to its log; note the address line (or its early end)."""
        with log:
            for line in out:
                log.write(line)
                log.flush()
                if not self._ready.is_set():
                    self._said.append(line.rstrip("\n"))
                    if line.startswith(READY):
                        self._ready.set()
        self._ready.set()  # it ended

    def feed(self, inbound: object) -> None:
        """The launcher's polled samples: the console hears the bus itself."""

    def refresh(self) -> bool:
        """Nothing to draw: the console's page draws itself."""
        return False

    def close(self) -> None:
        """Let the console end on control/end; terminate it after a grace."""
        proc, self.proc = self.proc, None
        if proc is None:
            return
        with contextlib.suppress(subprocess.TimeoutExpired):
            proc.wait(GRACE)
        if proc.poll() is None:
            proc.terminate()
            try:
                proc.wait(GRACE)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()


def unlistenable(where: tuple[str, int]) -> str | None:
    """Why the page cannot be served at ``where`` (an address taken, or not this machine's)."""
    host, port = where
    try:
        family = socket.AF_INET6 if ":" in host else socket.AF_INET
        socket.create_server((host, port), family=family).close()
    except OSError as exc:
        return f"{host}:{port}: cannot listen there: {exc.strerror or exc}"
    return None


def replay_console(run_dir: Path, where: tuple[str, int]) -> int:
    """``cams replay RUN --console``: the recording's console, on a time slider, until Ctrl-C."""
    from cams.console.replay import serve_replay
    from cams.tools.run import ReportError

    try:
        return serve_replay(run_dir, where, lambda url: print(f"cams replay: console on {url}"))
    except ReportError as exc:
        print(f"cams replay: {exc}", file=sys.stderr)
        return EXIT_INVALID
    except OSError as exc:
        host, port = where
        print(f"cams replay: --console {host}:{port}: {exc.strerror or exc}", file=sys.stderr)
        return EXIT_INVALID
