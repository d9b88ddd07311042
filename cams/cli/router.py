"""``cams router``: run one zenoh router of a mission's bus, apart from mission control."""

from __future__ import annotations

import argparse
import sys

from cams.cli.common import (
    EXIT_FAILED,
    EXIT_INVALID,
    EXIT_OK,
    command,
    setup_logging,
    zenoh_config_option,
)
from cams.net.bus import BusConfig, BusRefused


def cmd_router(args: argparse.Namespace) -> int:
    """Route until SIGINT or SIGTERM."""
    from cams.runtime.router import serve

    try:
        config = BusConfig(
            mode="router",
            listen=tuple(args.listen),
            connect=tuple(args.connect),
            zenoh_config=args.zenoh_config,
        )
        if not config.endpoints():
            raise ValueError("no endpoint: give --listen EP (or endpoints in --zenoh-config)")
    except ValueError as exc:
        print(f"cams router: {exc}", file=sys.stderr)
        return EXIT_INVALID
    setup_logging()
    try:
        serve(config)
    except BusRefused as exc:
        print(f"cams router: {exc}", file=sys.stderr, flush=True)
        return EXIT_FAILED
    return EXIT_OK


def add_router(sub: argparse._SubParsersAction) -> None:
    """Add ``cams router`` to the sub-commands."""
    p = command(
        sub,
        "router",
        help="run a zenoh router of a mission's bus, apart from mission control",
        description="A zenoh router and nothing else: list it in the mission's "
        "[bus] routers and every CAMS process (control, robots, viewers) joins it as a "
        "client. Give each router the others with --connect so that they link up; "
        "a process that knows several routers moves to another when one is lost. "
        "Multicast scouting is off. Ends cleanly on Ctrl-C or SIGTERM.",
    )
    p.add_argument(
        "--listen",
        action="append",
        default=[],
        metavar="EP",
        help="endpoint to listen on, e.g. tcp/0.0.0.0:7447 (repeatable)",
    )
    p.add_argument(
        "--connect",
        action="append",
        default=[],
        metavar="EP",
        help="another router of the mission to link to, e.g. tcp/10.0.0.2:7447 (repeatable)",
    )
    zenoh_config_option(p)
    p.set_defaults(handler=cmd_router)
