"""``cams ros2-sim``: a mission robot's simulated body as a ROS 2 robot over rmw_zenoh."""

from __future__ import annotations

import argparse
import sys

from cams.cli.common import (
    EXIT_FAILED,
    EXIT_INVALID,
    EXIT_OK,
    command,
    join_timeout_option,
    load,
    setup_logging,
)
from cams.net.bus import BusConfig, BusRefused
from cams.net.ros2 import DISTROS, robot_namespace

PROG = "cams ros2-sim"


def cmd_ros2_sim(args: argparse.Namespace) -> int:
    """Serve the robot until SIGINT or SIGTERM."""
    from cams.runtime import ros2_sim

    mission = load(args.mission)
    if mission is None:
        return EXIT_INVALID
    try:
        robot = mission.robot(args.id).id
        config = ros2_sim.SimConfig(
            robot=robot,
            namespace=args.namespace or robot_namespace(robot),
            node=args.node,
            domain=args.domain,
            distro=args.distro,
            cmd_vel=args.cmd_vel,
            odom=args.odom,
            battery=args.battery,
            rate=args.rate,
            odom_rate=args.odom_rate,
            odom_latency=args.odom_latency,
            odom_noise=args.odom_noise,
            battery_wh=args.battery_wh,
            cmd_timeout=args.cmd_timeout,
        )
        if not args.listen and not args.connect:
            raise ValueError("no zenoh endpoint: give --listen EP and/or --connect EP")
        bus = BusConfig(
            mode="client" if not args.listen else "peer",  # a client of rmw_zenohd's router
            listen=tuple(args.listen),
            connect=tuple(args.connect),
            connect_timeout=args.join_timeout,
        )
    except (KeyError, ValueError) as exc:
        print(f"{PROG}: {exc.args[0]}", file=sys.stderr)
        return EXIT_INVALID
    setup_logging()
    try:
        ros2_sim.serve(mission, config, bus)
    except BusRefused as exc:
        print(f"{PROG} {config.robot}: {exc}", file=sys.stderr, flush=True)
        return EXIT_FAILED
    return EXIT_OK


def add_ros2_sim(sub: argparse._SubParsersAction) -> None:
    """Add ``cams ros2-sim`` to the sub-commands."""
    p = command(
        sub,
        "ros2-sim",
        help="serve a mission robot's simulated body as a ROS 2 robot over rmw_zenoh",
        description="A ROS 2 robot anyone can run without ROS: robot ID's simulated body "
        "(its model, start pose, terrain and seed) takes geometry_msgs/Twist on cmd_vel and "
        "publishes nav_msgs/Odometry (in its own odom frame, from its start pose) and "
        "sensor_msgs/BatteryState, on wall time, with rmw_zenoh's keys, attachment and "
        "liveliness tokens. It halts on its own when cmd_vel goes stale and drops (and "
        "counts) a cmd_vel without rmw_zenoh's attachment. Multicast scouting is off. "
        "Ends cleanly, halted, on Ctrl-C or SIGTERM.",
    )
    p.add_argument("--mission", required=True, metavar="FILE", help="mission file (TOML)")
    p.add_argument("--id", required=True, help="robot id from the mission")
    ros = p.add_argument_group("ROS 2")
    ros.add_argument("--namespace", metavar="NS", help="node namespace (default /ID)")
    ros.add_argument("--node", default="base", metavar="NAME", help="node name (base)")
    ros.add_argument("--domain", type=int, default=0, metavar="N", help="ROS_DOMAIN_ID (0)")
    ros.add_argument("--distro", choices=DISTROS, default="jazzy", help="ROS 2 distro (jazzy)")
    for option, default, what in (
        ("--cmd-vel", "cmd_vel", "geometry_msgs/Twist in"),
        ("--odom", "odom", "nav_msgs/Odometry out"),
        ("--battery", "battery_state", "sensor_msgs/BatteryState out"),
    ):
        ros.add_argument(
            option, default=default, metavar="TOPIC", help=f"{what}, under NS ({default})"
        )
    body = p.add_argument_group("body")
    for option, number, what in (
        ("--rate", 100.0, "Hz of the body's integration"),
        ("--odom-rate", 50.0, "Hz of odometry"),
        ("--odom-latency", 0.0, "seconds from measurement to publication (stamp: measured)"),
        ("--odom-noise", 0.0, "metres: std of Gaussian position noise on odometry (seeded)"),
        ("--battery-wh", 500.0, "watt-hours of the battery the body's energy drains"),
        ("--cmd-timeout", 0.5, "seconds without cmd_vel before the base halts"),
    ):
        body.add_argument(
            option, type=float, default=number, metavar="X", help=f"{what} ({number:g})"
        )
    g = p.add_argument_group("zenoh (at least one endpoint; a client with only --connect)")
    g.add_argument(
        "--listen", action="append", default=[], metavar="EP", help="listen on EP (repeatable)"
    )
    g.add_argument(
        "--connect",
        action="append",
        default=[],
        metavar="EP",
        help="connect to EP, e.g. rmw_zenohd's tcp/127.0.0.1:7447 (repeatable)",
    )
    join_timeout_option(g, 60.0, "reach a --connect endpoint")
    p.set_defaults(handler=cmd_ros2_sim)
