"""What every ``cams`` sub-command shares: exit codes, loading, option groups, the parser shape."""

from __future__ import annotations

import argparse
import json
import logging
import math
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from cams.config.mission import Mission, load_mission
from cams.config.schema import ValidationError
from cams.net.bus import BusConfig
from cams.net.credentials import SecurityError, open_dir

EXIT_OK = 0
EXIT_FAILED = 1  # the mission ran but did not succeed, or a runtime fault
EXIT_INVALID = 2  # bad command line or invalid input file
EXIT_UNREACHABLE = 3  # a goal that no path reaches
EXIT_MISSED = 4  # cams plan: the robot ended outside the goal tolerance
EXIT_INTERRUPTED = 130  # Ctrl-C

EPILOG = f"""\
exit codes:
  {EXIT_OK}    success
  {EXIT_FAILED}    the mission failed or timed out, or a process faulted
  {EXIT_INVALID}    bad command line or invalid mission/robot file (every problem is listed)
  {EXIT_UNREACHABLE}    a goal cannot be reached (cams plan)
  {EXIT_MISSED}    the robot ended outside the goal tolerance: missed (cams plan)
  {EXIT_INTERRUPTED}  interrupted (Ctrl-C)

Run 'cams COMMAND --help' for the options of one command.
"""


def print_problems(path: str, exc: ValidationError) -> None:
    """Every problem of an invalid input file, on stderr."""
    print(f"{path}: invalid, {len(exc.problems)} problem(s):", file=sys.stderr)
    for line in exc.problems:
        print(f"  {line}", file=sys.stderr)


def load(path: str, *, feasible: bool = False) -> Mission | None:
    """The validated mission, or None after printing every problem.

    With ``feasible``, also check start poses and task points against the prior
    map, and tasks against one battery's energy (builds the terrain, so only the
    commands that start a mission do it).
    """
    try:
        mission = load_mission(path)
        if feasible:
            from cams.team.reach import check_energy  # planning work: only when asked
            from cams.world.feasibility import check_feasible  # numpy/scipy work: only when asked

            check_feasible(mission)
            check_energy(mission)  # every task fits one battery (with [[chargers]] only)
        for line in mission.warnings:
            print(line, file=sys.stderr)
        return mission
    except ValidationError as exc:
        print_problems(path, exc)
        return None


def _number(text: str, kind: type[int] | type[float], ok: Callable[[Any], bool], what: str) -> Any:
    """``text`` as a ``kind`` that is ``ok``, else argparse's error expecting ``what``."""
    try:
        value = kind(text)
    except ValueError:
        value = None
    if value is None or not ok(value):
        raise argparse.ArgumentTypeError(f"expected {what}, found {text!r}")
    return value


def speed(text: str) -> float:
    """``--speed``: simulated seconds per wall second, or ``max`` for as fast as possible."""
    if text.lower() in ("max", "inf"):
        return math.inf
    return float(_number(text, float, lambda v: v > 0, "a number > 0 or 'max'"))


def wall_speed_refusal(mission: Mission, speed: float | None) -> str | None:
    """Why ``--speed`` cannot run this mission: the field clock needs a finite pace."""
    if mission.file.mission.clock == "wall" and speed is not None and not math.isfinite(speed):
        return '--speed max: the mission\'s clock = "wall" paces each robot; give a finite --speed'
    from cams.config.registry import load_driver  # validated: each loads

    real = [r.id for r in mission.robots if not load_driver(r.driver.name).steppable]
    if real and speed is not None and speed != 1.0:
        return (
            f"--speed {speed:g}: {', '.join(real)} drive(s) a real body, which knows no time "
            "but the wall's (speed 1)"
        )
    return None


def count(text: str) -> int:
    """A whole number >= 1."""
    return int(_number(text, int, lambda v: v >= 1, "a whole number >= 1"))


def per_process(text: str) -> str:
    """``--robots-per-process``: ``auto`` or a whole number >= 1."""
    return text if text == "auto" else str(count(text))


def json_object(text: str) -> dict:
    """A JSON object given on the command line."""
    try:
        value = json.loads(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"expected a JSON object, found {text!r}: {exc}") from None
    if not isinstance(value, dict):
        raise argparse.ArgumentTypeError(f"expected a JSON object, found {text!r}")
    return value


def seconds(text: str) -> float:
    """A finite number of wall seconds > 0."""
    return float(_number(text, float, lambda v: v > 0 and math.isfinite(v), "seconds > 0"))


def speed_options(p: argparse.ArgumentParser, what: str = "") -> None:
    """The --speed / --realtime pair (``what``: what the pace is of, for the help)."""
    group = p.add_mutually_exclusive_group()
    group.add_argument(
        "--speed",
        type=speed,
        metavar="X",
        help=(f"{what}: " if what else "")
        + "simulated seconds per wall second, or 'max' (default: the mission's)",
    )
    group.add_argument(
        "--realtime",
        dest="speed",
        action="store_const",
        const=1.0,
        help="run at wall-clock pace (speed 1), as a real robot would",
    )


def bus_options(p: argparse.ArgumentParser, mode: str) -> None:
    """The zenoh option group (mode, endpoints, scouting, config file).

    ``mode`` is the default; ``router`` (mission control's) becomes ``client`` when the
    process only connects, i.e. joins separate routers.
    """
    g = p.add_argument_group("zenoh bus")
    g.add_argument(
        "--mode",
        choices=("peer", "client", "router"),
        help=f"zenoh mode (default {mode})",
    )
    p.set_defaults(default_mode=mode)
    g.add_argument(
        "--listen",
        action="append",
        default=[],
        metavar="EP",
        help="endpoint to listen on, e.g. tcp/0.0.0.0:7500 (repeatable)",
    )
    g.add_argument(
        "--connect",
        action="append",
        default=[],
        metavar="EP",
        help="endpoint to connect to, e.g. tcp/10.0.0.1:7500 (repeatable)",
    )
    g.add_argument(
        "--multicast",
        action="store_true",
        default=None,
        help="switch on zenoh multicast scouting (off unless asked)",
    )
    zenoh_config_option(g)
    g.add_argument(
        "--secure",
        type=Path,
        metavar="DIR",
        help="join with this process's credentials from DIR (cams secure init): "
        "mutual TLS or user/password, and the mission's access-control list",
    )


def join_timeout_option(p: argparse._ActionsContainer, default: float, what: str) -> None:
    """``--join-timeout S``: how long this process waits for the bus before it exits 1."""
    p.add_argument(
        "--join-timeout",
        type=float,
        default=default,
        metavar="S",
        help=f"wall seconds to {what} before giving up, exit 1 ({default:g})",
    )


def zenoh_config_option(g: argparse._ActionsContainer) -> None:
    """``--zenoh-config FILE``."""
    g.add_argument(
        "--zenoh-config",
        type=Path,
        metavar="FILE",
        help="a zenoh JSON5 configuration (TLS, authentication, endpoints) to start from",
    )


def security_dir(args: argparse.Namespace, mission: Mission) -> Path | None:
    """``--secure DIR``, else the mission's ``[bus] security`` (relative to the mission file)."""
    if getattr(args, "secure", None):
        return Path(args.secure)
    if mission.file.bus.security:
        return mission.path.parent / mission.file.bus.security
    return None


def check_security(directory: Path, mission_id: str, identity: str, endpoints: list[str]) -> None:
    """The directory is for this mission, holds ``identity``, and fits the endpoints.

    Raises:
        ValueError: it does not, said in one line.
    """
    try:
        sec = open_dir(directory, mission_id)
        sec.identity(identity)
    except SecurityError as exc:
        raise ValueError(str(exc)) from None
    plain = [ep for ep in endpoints if not ep.startswith("tls/")]
    if sec.auth == "mtls" and plain:
        raise ValueError(f"{directory}: mutual TLS needs tls/ endpoints, found {', '.join(plain)}")


def bus_config(
    args: argparse.Namespace, mission: Mission, role: str, identity: str | None = None
) -> BusConfig:
    """CLI endpoints, else the mission's ``[bus]`` routers or control, else the config file's.

    Every process joins all of ``[bus] routers`` as a client; without routers,
    control listens on ``[bus] control`` as the router and the others connect to it.
    """
    listen, connect = list(args.listen), list(args.connect)
    bus = mission.file.bus
    if not listen and not connect:
        if bus.routers:
            connect += bus.routers
        elif bus.control:
            (listen if role == "control" else connect).append(bus.control)
    multicast = bus.multicast if args.multicast is None else args.multicast
    security = security_dir(args, mission)
    mode = args.mode or args.default_mode
    if args.mode is None and mode == "router" and connect and not listen:
        mode = "client"  # routing is done by separate routers
    config = BusConfig(
        mode=mode,
        listen=tuple(listen),
        connect=tuple(connect),
        multicast=multicast,
        zenoh_config=args.zenoh_config,
        security=security,
        identity=(identity or role) if security else None,
        connect_timeout=getattr(args, "join_timeout", None),  # every wait for a router is bounded
    )
    endpoints = config.endpoints()
    if not endpoints:
        raise ValueError(
            f"{role}: no zenoh endpoint: give --listen/--connect, set [bus] routers or control in "
            f"{mission.path} or endpoints in the --zenoh-config file"
        )
    if security is not None and bus.routers and not args.listen and not args.connect:
        raise ValueError(
            f"--secure with [bus] routers in {mission.path}: the access-control list is "
            "enforced by mission control as the router, and separate routers do not carry it "
            "yet; let control --listen and the others --connect to it"
        )
    if security is not None:
        check_security(security, mission.id, config.identity or role, endpoints)
    return config


def lockstep_options(p: argparse.ArgumentParser, defaults: bool = True) -> None:
    """``--ack-timeout`` and ``--rejoin-grace`` (``cams run`` passes them on to control)."""
    from cams.runtime.mission_control import REJOIN_GRACE

    p.add_argument(
        "--ack-timeout",
        type=seconds,
        default=10.0 if defaults else None,
        metavar="S",
        help="wall seconds a robot may take to acknowledge a tick before it is "
        "declared failed and leaves the lockstep (10)",
    )
    p.add_argument(
        "--rejoin-grace",
        type=seconds,
        default=REJOIN_GRACE if defaults else None,
        metavar="S",
        help="wall seconds to wait for a robot to come back once none is left "
        f"before the mission fails ({REJOIN_GRACE:g})",
    )


def already_recorded(run_dir: Path, resume: bool, command: str) -> str | None:
    """Why a run directory cannot take a new recording: it holds one (None with resume)."""
    from cams.runtime.resume import recorded  # only the commands that record need it

    if resume or not recorded(run_dir):
        return None
    return (
        f"{run_dir}: already holds a recording (bus.msgpack); give another --out, or resume it "
        f"with {command} --resume {run_dir}"
    )


def setup_logging(by_thread: bool = False) -> None:
    """Log lines on stdout, which the launcher sends to logs/<process>.log.

    ``by_thread``: each line names its thread (a host's robot, by its id).
    """
    logging.basicConfig(
        level=logging.INFO,
        stream=sys.stdout,
        format="%(asctime)s " + ("%(threadName)s " if by_thread else "") + "%(name)s "
        "%(levelname)s %(message)s",
    )


def command(sub: argparse._SubParsersAction, name: str, **kw: str) -> argparse.ArgumentParser:
    """A sub-command parser: every one ends its --help with the exit codes."""
    return sub.add_parser(
        name, epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter, **kw
    )
