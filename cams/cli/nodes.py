"""The sub-commands that run one process of a mission on its own: control and robot."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence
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
    json_object,
    load,
    lockstep_options,
    seconds,
    setup_logging,
    speed_options,
    wall_speed_refusal,
)
from cams.cli.foxglove import foxglove_option, spawn_viewer, stop_viewer
from cams.config.mission import Mission
from cams.config.traffic import traffic_mode
from cams.net.bus import BusConfig, BusRefused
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
        traffic_mode()  # CAMS_TRAFFIC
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
            processes=args.processes,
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
    p.add_argument(
        "--processes",
        type=json_object,
        metavar="JSON",
        help="the robots' processes, as cams run chose them, to record in meta.json",
    )
    speed_options(p)
    foxglove_option(p)
    bus_options(p, "router")
    p.set_defaults(handler=cmd_control)


def _serve_robots(
    args: argparse.Namespace,
    prog: str,
    ids: Callable[[Mission], Sequence[str]],
    serve: Callable[[Mission, dict[str, BusConfig], Performance | None], bool],
) -> int:
    """Check what ``cams robot`` or ``cams host`` was given, then serve its robots."""
    mission = load(args.mission)
    if mission is None:
        return EXIT_INVALID
    if (why := wall_speed_refusal(mission, args.speed)) is not None:
        print(f"{prog}: {why}", file=sys.stderr)
        return EXIT_INVALID
    try:
        configs = {rid: bus_config(args, mission, "robot", rid) for rid in ids(mission)}
    except (KeyError, ValueError) as exc:
        print(f"{prog}: {exc.args[0]}", file=sys.stderr)
        return EXIT_INVALID
    try:
        performance = Performance.load(args.learn) if args.learn else None
    except ValueError as exc:
        print(f"{prog}: {exc}", file=sys.stderr)
        return EXIT_INVALID
    setup_logging(by_thread=len(configs) > 1)
    try:
        return EXIT_OK if serve(mission, configs, performance) else EXIT_FAILED
    except BusRefused as exc:
        print(f"{prog} {','.join(configs)}: {exc}", file=sys.stderr, flush=True)
        return EXIT_FAILED


def cmd_robot(args: argparse.Namespace) -> int:
    """Run one robot node until mission control ends the mission."""
    from cams.runtime import robot_process

    return _serve_robots(
        args,
        "cams robot",
        lambda mission: [mission.robot(args.id).id],
        lambda mission, configs, performance: robot_process.main(
            mission, args.id, configs[args.id], performance, args.control_timeout, args.speed
        ),
    )


def cmd_host(args: argparse.Namespace) -> int:
    """Run several robot nodes in this process until mission control ends the mission."""
    from cams.runtime import host

    return _serve_robots(
        args,
        "cams host",
        lambda mission: host.ids_of(args.ids, mission),
        lambda mission, configs, performance: host.main(
            mission, configs, performance, args.control_timeout, args.speed
        ),
    )


def _node_options(p: argparse.ArgumentParser) -> None:
    """The options ``cams robot`` and ``cams host`` share (all but which robots)."""
    p.add_argument("--mission", required=True, metavar="FILE", help="mission file (TOML)")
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
    p.add_argument("--id", required=True, help="robot id from the mission")
    _node_options(p)
    p.set_defaults(handler=cmd_robot)


def add_host(sub: argparse._SubParsersAction) -> None:
    """Add ``cams host`` to the sub-commands."""
    p = command(
        sub,
        "host",
        help="run several robot nodes in one process (each its own session and token)",
        description="Several robots in one process, like a ROS 2 component container: "
        "each node has its own zenoh session, liveliness token and thread and fails on "
        "its own; they share the process's imports and one subscription to what every "
        "robot hears, decoded once. Faults reach a hosted robot on control/fault "
        "(cams run tells them): kill ends that node alone, hang blocks it like freeze.",
    )
    p.add_argument(
        "--ids", required=True, metavar="A,B,...", help="robot ids from the mission, by commas"
    )
    _node_options(p)
    p.set_defaults(handler=cmd_host)
