"""The sub-commands that run one process of a mission on its own: control and robot."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from cams.cli.common import (
    EXIT_FAILED,
    EXIT_INTERRUPTED,
    EXIT_INVALID,
    EXIT_OK,
    already_recorded,
    bus_config,
    bus_options,
    command,
    join_timeout_option,
    load,
    lockstep_options,
    seconds,
    setup_logging,
    speed_options,
    wall_speed_refusal,
)
from cams.cli.foxglove import foxglove_option, spawn_viewer, stop_viewer
from cams.net.bus import BusRefused
from cams.net.record import unwritable
from cams.team.learning import Performance


def cmd_control(args: argparse.Namespace) -> int:
    """Run mission control until the mission ends."""
    from cams.runtime import mission_control
    from cams.runtime.resume import CannotResume

    mission = load(args.mission)
    if mission is None:
        return EXIT_INVALID
    if (why := wall_speed_refusal(mission, args.speed)) is not None:
        print(f"cams control: {why}", file=sys.stderr)
        return EXIT_INVALID
    try:
        config = bus_config(args, mission, "control")
    except ValueError as exc:
        print(f"cams control: {exc}", file=sys.stderr)
        return EXIT_INVALID
    if args.foxglove and not config.listen and not config.connect:
        print(
            "cams control: --foxglove: the viewer joins on a --listen or --connect endpoint; "
            "give one",
            file=sys.stderr,
        )
        return EXIT_INVALID
    if args.resume and args.out and args.out != args.resume:
        print("cams control: --resume DIR is the run directory; drop --out", file=sys.stderr)
        return EXIT_INVALID
    out = args.resume or args.out or Path("runs") / f"{mission.id}-control"
    if (
        why := unwritable(out) or already_recorded(out, bool(args.resume), "cams control")
    ) is not None:
        print(f"cams control: {why}", file=sys.stderr)
        return EXIT_INVALID
    setup_logging()
    viewer = spawn_viewer(args, config.listen or config.connect) if args.foxglove else None
    try:
        result, reason = mission_control.main(
            mission,
            config,
            out,
            speed=args.speed,
            ack_timeout=args.ack_timeout,
            join_timeout=args.join_timeout,
            rejoin_grace=args.rejoin_grace,
            wait_for=args.wait_for,
            resume=bool(args.resume),
        )
    except CannotResume as exc:
        print(f"cams control: --resume: {exc}", file=sys.stderr, flush=True)
        return EXIT_INVALID
    except BusRefused as exc:
        print(f"cams control: {exc}", file=sys.stderr, flush=True)
        return EXIT_FAILED
    finally:
        if viewer is not None:
            stop_viewer(viewer, grace=10.0)
    if reason == mission_control.INTERRUPTED:
        return EXIT_INTERRUPTED
    return EXIT_OK if result == mission_control.SUCCEEDED else EXIT_FAILED


def add_control(sub: argparse._SubParsersAction) -> None:
    """Add ``cams control`` to the sub-commands."""
    p = command(
        sub,
        "control",
        help="run mission control: clock, task ledger, summary",
        description="Mission control: publishes the simulated clock in lockstep "
        'with the live robots (none with [mission] clock = "wall": the robots keep '
        "their own), keeps the task ledger, records the bus and writes DIR/summary.json.",
    )
    p.add_argument("--mission", required=True, metavar="FILE", help="mission file (TOML)")
    p.add_argument("--out", type=Path, metavar="DIR", help="run directory (recording, summary)")
    p.add_argument(
        "--resume",
        type=Path,
        metavar="RUN_DIR",
        help="restart on this run directory: rebuild the task ledger, the clock and each "
        "robot's last state from its recording and go on from the last tick (the robots "
        "wait for a lost control: cams robot --control-timeout)",
    )
    lockstep_options(p)
    p.add_argument(
        "--join-timeout",
        type=float,
        default=60.0,
        metavar="S",
        help="wall seconds to reach a router (with --connect) and for every robot to join (60)",
    )
    p.add_argument(
        "--wait-for",
        action="append",
        default=[],
        metavar="ID",
        help="also wait for ID's alive token before the first tick (repeatable; "
        "cams run passes 'operator' when it strikes faults or shows the live view)",
    )
    speed_options(p)
    foxglove_option(p)
    bus_options(p, "router")
    p.set_defaults(handler=cmd_control)


def cmd_robot(args: argparse.Namespace) -> int:
    """Run one robot node until mission control ends the mission."""
    from cams.runtime import robot_process

    mission = load(args.mission)
    if mission is None:
        return EXIT_INVALID
    if (why := wall_speed_refusal(mission, args.speed)) is not None:
        print(f"cams robot: {why}", file=sys.stderr)
        return EXIT_INVALID
    try:
        mission.robot(args.id)
        config = bus_config(args, mission, "robot", args.id)
    except (KeyError, ValueError) as exc:
        print(f"cams robot: {exc.args[0]}", file=sys.stderr)
        return EXIT_INVALID
    try:
        performance = Performance.load(args.learn) if args.learn else None
    except ValueError as exc:
        print(f"cams robot: {exc}", file=sys.stderr)
        return EXIT_INVALID
    setup_logging()
    try:
        ended = robot_process.main(
            mission, args.id, config, performance, args.control_timeout, args.speed
        )
        return EXIT_OK if ended else EXIT_FAILED
    except BusRefused as exc:
        print(f"cams robot {args.id}: {exc}", file=sys.stderr, flush=True)
        return EXIT_FAILED


def add_robot(sub: argparse._SubParsersAction) -> None:
    """Add ``cams robot`` to the sub-commands."""
    p = command(
        sub,
        "robot",
        help="run one robot node (body, behaviours, ALLIANCE)",
        description="One robot: the simulated body, its behaviours and its "
        "ALLIANCE engine, stepping on mission control's clock (or its own, "
        'with [mission] clock = "wall").',
    )
    p.add_argument("--mission", required=True, metavar="FILE", help="mission file (TOML)")
    p.add_argument("--id", required=True, help="robot id from the mission")
    join_timeout_option(p, 120.0, "reach a router (or control's endpoint), then see control")
    p.add_argument(
        "--control-timeout",
        type=seconds,
        default=60.0,
        metavar="S",
        help="wall seconds to keep state and wait for mission control once its token is gone "
        "(a link outage, a restart) before giving up, exit 1 (60)",
    )
    p.add_argument("--learn", type=Path, metavar="FILE", help="start from this learning file")
    speed_options(p, 'with [mission] clock = "wall", the pace of the robot\'s own clock')
    bus_options(p, "client")
    p.set_defaults(handler=cmd_robot)
