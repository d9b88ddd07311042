"""The ``cams`` command: one sub-command per job, all sharing the exit codes of :mod:`.common`."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence

from cams import __version__
from cams.cli import (
    console,
    foxglove,
    mission,
    nodes,
    operate,
    plugins,
    ros2,
    router,
    secure,
    tools,
)
from cams.cli.common import (
    EPILOG,
    EXIT_FAILED,
    EXIT_INTERRUPTED,
    EXIT_INVALID,
    EXIT_MISSED,
    EXIT_OK,
    EXIT_UNREACHABLE,
)

__all__ = [
    "EXIT_FAILED",
    "EXIT_INTERRUPTED",
    "EXIT_INVALID",
    "EXIT_MISSED",
    "EXIT_OK",
    "EXIT_UNREACHABLE",
    "build_parser",
    "main",
]


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every sub-command."""
    parser = argparse.ArgumentParser(
        prog="cams",
        description="CAMS, the Cooperative Autonomous Mining System: a team of robot processes "
        "that coordinate with ALLIANCE over Eclipse Zenoh to prepare a site on rough terrain.",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--version", action="version", version=f"cams {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")

    mission.add_validate(sub)
    tools.add_motivation(sub)
    tools.add_plan(sub)
    mission.add_run(sub)
    nodes.add_control(sub)
    nodes.add_robot(sub)
    nodes.add_host(sub)
    router.add_router(sub)
    operate.add_operator_verbs(sub)
    ros2.add_ros2_sim(sub)
    mission.add_replay(sub)
    mission.add_report(sub)
    foxglove.add_export(sub)
    foxglove.add_foxglove(sub)
    console.add_console(sub)
    plugins.add_behaviors(sub)
    plugins.add_new_behavior(sub)
    secure.add_secure(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``cams`` console script."""
    parser = build_parser()
    args = parser.parse_args(argv)
    handler: Callable[[argparse.Namespace], int] | None = getattr(args, "handler", None)
    if handler is None:
        parser.print_help()
        return EXIT_INVALID
    try:
        return handler(args)
    except KeyboardInterrupt:
        print("cams: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
