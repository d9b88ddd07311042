"""Foxglove sub-commands and options: ``cams export``, ``cams foxglove``, ``--foxglove [PORT]``.

The server always runs outside robots and mission control: in ``cams run``'s
launcher, in ``cams replay``, or in a ``cams foxglove`` process of its own
(which ``cams control --foxglove`` starts beside mission control).
"""

from __future__ import annotations

import argparse
import contextlib
import subprocess
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from cams.cli.common import (
    EXIT_FAILED,
    EXIT_INTERRUPTED,
    EXIT_INVALID,
    EXIT_OK,
    command,
    join_timeout_option,
    load,
)

if TYPE_CHECKING:
    from cams.config.mission import Mission
    from cams.tools.foxglove.live import FoxgloveLive

DEFAULT = "127.0.0.1:8765"  # Foxglove's default port, on loopback


def address(text: str) -> tuple[str, int]:
    """``--foxglove``'s ``[HOST:]PORT``."""
    host, _, port = text.rpartition(":")
    try:
        number = int(port)
    except ValueError:
        number = -1
    if not 0 <= number <= 65535 or (_ and not host):
        raise argparse.ArgumentTypeError(
            f"expected PORT or HOST:PORT with PORT 0-65535, found {text!r}"
        )
    return host or "127.0.0.1", number


def foxglove_option(p: argparse.ArgumentParser) -> None:
    """``--foxglove [[HOST:]PORT]``: serve the mission to Foxglove while it runs."""
    p.add_argument(
        "--foxglove",
        nargs="?",
        const=address(DEFAULT),
        type=address,
        metavar="[HOST:]PORT",
        help="serve a Foxglove WebSocket live view (default 127.0.0.1:8765; "
        "in Foxglove: Open connection, Foxglove WebSocket, ws://HOST:PORT)",
    )


def start_live(
    where: tuple[str, int], mission: Mission, prog: str, *, every_state: bool = False
) -> FoxgloveLive | None:
    """The started server, its address printed; None after a one-line error (port taken)."""
    from cams.tools.foxglove.live import FoxgloveLive  # the SDK loads only when asked for
    from cams.tools.run import ReportError

    try:
        live = FoxgloveLive(mission, *where, every_state=every_state)
    except ReportError as exc:
        print(f"{prog}: {exc}", file=sys.stderr)
        return None
    print(f"{prog}: Foxglove live view on {live.url}", flush=True)
    return live


def cmd_export(args: argparse.Namespace) -> int:
    """Write a recorded run as MCAP."""
    from cams.tools.foxglove.export import export_mcap
    from cams.tools.run import ReportError

    try:
        done = export_mcap(args.dir, args.mcap)
    except ReportError as exc:
        print(f"cams export: {exc}", file=sys.stderr)
        return EXIT_INVALID
    note = f", {done.malformed} malformed left out" if done.malformed else ""
    print(
        f"cams export: wrote {done.path}: {done.messages} messages to t={done.sim_time:.1f} s{note}"
    )
    return EXIT_OK


def add_export(sub: argparse._SubParsersAction) -> None:
    """Add ``cams export`` to the sub-commands."""
    p = command(
        sub,
        "export",
        help="write a run's recording as MCAP, with the Foxglove live view's channels",
        description="Read RUN_DIR (meta.json, bus.msgpack, the mission) and write an MCAP file "
        "with the same channels as `cams run --foxglove`: terrain grid, site, robot frames, "
        "tracks and plans, motivation, task progress, motion and the event log, stamped "
        "with simulated time. Open it in Foxglove or read it with any MCAP reader.",
    )
    p.add_argument("dir", type=Path, metavar="RUN_DIR", help="run directory of `cams run`")
    p.add_argument("--mcap", required=True, type=Path, metavar="FILE", help="MCAP file to write")
    p.set_defaults(handler=cmd_export)


def cmd_foxglove(args: argparse.Namespace) -> int:
    """Serve a running mission to Foxglove until mission control ends it."""
    from cams.net.bus import Bus, BusConfig, BusRefused, Keys
    from cams.net.messages import Control

    mission = load(args.mission)
    if mission is None:
        return EXIT_INVALID
    live = start_live(args.foxglove or address(DEFAULT), mission, "cams foxglove")
    if live is None:
        return EXIT_INVALID
    try:
        config = BusConfig(
            mode="client", connect=tuple(args.connect), connect_timeout=args.join_timeout
        )
        with Bus(Keys(mission.id), config) as bus:
            try:
                bus.subscribe(bus.keys.control())
                live.subscribe(bus)
                while True:
                    got = bus.poll(0.2)
                    live.refresh()
                    if got is not None and isinstance(got.message, Control) and got.ident == "end":
                        break
            finally:
                live.close()  # while the bus is open: it takes the last samples
    except BusRefused as exc:
        print(f"cams foxglove: {exc}", file=sys.stderr, flush=True)
        return EXIT_FAILED
    except KeyboardInterrupt:
        return EXIT_INTERRUPTED
    finally:
        live.close()  # the server, if the bus never opened
    return EXIT_OK


def add_foxglove(sub: argparse._SubParsersAction) -> None:
    """Add ``cams foxglove`` to the sub-commands."""
    p = command(
        sub,
        "foxglove",
        help="serve a running mission to Foxglove, joining it by endpoint",
        description="Join a mission's bus as a zenoh client and serve it as a Foxglove "
        "WebSocket live view until mission control ends the mission.",
    )
    p.add_argument("--mission", required=True, metavar="FILE", help="mission file (TOML)")
    p.add_argument(
        "--connect",
        action="append",
        required=True,
        metavar="EP",
        help="zenoh endpoint of mission control or a router, e.g. tcp/10.0.0.1:7500 (repeatable)",
    )
    join_timeout_option(p, 60.0, "reach an endpoint")
    foxglove_option(p)
    p.set_defaults(handler=cmd_foxglove)


def spawn_viewer(args: argparse.Namespace, where: tuple[str, ...]) -> subprocess.Popen[bytes]:
    """``cams foxglove`` beside ``cams control``: on control's listen endpoints, or its routers."""
    host, port = args.foxglove
    connect = [ep.replace("0.0.0.0", "127.0.0.1").replace("[::]", "[::1]") for ep in where]
    return subprocess.Popen(
        [sys.executable, "-m", "cams.cli", "foxglove", "--mission", args.mission]
        + [a for ep in connect for a in ("--connect", ep)]
        + ["--foxglove", f"{host}:{port}"],
        stdin=subprocess.DEVNULL,
    )


def stop_viewer(proc: subprocess.Popen[bytes], grace: float) -> None:
    """Let the viewer end on ``control/end``; terminate it if it has not after ``grace`` s."""
    with contextlib.suppress(subprocess.TimeoutExpired):
        proc.wait(grace)
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(grace)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
