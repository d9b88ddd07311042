"""The operator's verbs: ``cams pause|resume|stop|release``, ``cams task cancel``.

Each joins a running mission's bus as the operator (with ``--secure``, the
``operator`` identity: the access-control list lets only it say these), waits
until whoever is to act on the command holds its liveliness token (so the router
routes the command to it), puts one ``control/<verb>`` and leaves (``cams task cancel``:
``control/cancel``). Which mission:
``--mission FILE``, or ``--run RUN_DIR``, whose ``meta.json`` names the mission
file and the endpoints mission control was on. A verb is one :func:`verb` call,
so every one takes the same options and ends the same way: 0 sent, 1 nobody to
hear it within ``--join-timeout``, 2 bad arguments (one line saying which).
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path

from cams.cli.common import (
    EXIT_FAILED,
    EXIT_INVALID,
    EXIT_OK,
    bus_config,
    bus_options,
    command,
    join_timeout_option,
    load,
)
from cams.config.mission import Mission
from cams.net.bus import CONTROL_ID, OPERATOR_ID, Bus, BusRefused, Keys
from cams.net.messages import Control
from cams.net.record import read_meta
from cams.runtime.orders import ACCEPTED

JOIN_TIMEOUT = 30.0  # wall seconds to reach the bus and see whom a command is for

#: Whom a verb waits for on the bus: ids, any of whose tokens will do.
Whom = Callable[[argparse.Namespace, Mission], Sequence[str]]


def add_operator_verbs(sub: argparse._SubParsersAction) -> None:
    """Add every operator verb to the sub-commands."""
    verb(
        sub,
        "pause",
        "pause the mission: every robot stops and holds until cams resume",
        lambda args, mission: [CONTROL_ID],
    )
    verb(
        sub,
        "resume",
        "end a pause: the robots drive on",
        lambda args, mission: [CONTROL_ID],
    )
    for name, what in (
        ("stop", "all-stop: the robot stops within one tick and holds until cams release"),
        ("release", "let a robot stopped, or held for a lost link, drive on"),
    ):
        p = verb(sub, name, what, _robots)
        which = p.add_mutually_exclusive_group(required=True)
        which.add_argument("robot", nargs="?", metavar="ROBOT", help="the robot's id")
        which.add_argument("--all", action="store_true", help="every robot of the mission")
    tasks = command(sub, "task", help="change a running mission's tasks").add_subparsers(
        dest="action", required=True, metavar="ACTION"
    )
    p = verb(
        tasks,
        "cancel",
        "cancel a task: its holder stops it, nobody takes it up, its dependents fail",
        lambda args, mission: [CONTROL_ID],
        answered=True,
    )
    p.add_argument("task", metavar="ID", help="the task's id")


def _robots(args: argparse.Namespace, mission: Mission) -> list[str]:
    """The robot a command names, or every robot of the mission."""
    return [args.robot] if args.robot else [r.id for r in mission.robots]


def verb(
    sub: argparse._SubParsersAction, name: str, what: str, whom: Whom, answered: bool = False
) -> argparse.ArgumentParser:
    """Add the verb ``NAME``: say ``control/NAME`` once ``whom`` is on the bus.

    With ``answered``, mission control answers it on ``control/reply``
    (:mod:`cams.runtime.orders`): exit 0 accepted, 2 refused, 1 no answer.
    """
    p = command(
        sub,
        name,
        help=what,
        description=f"{what[0].upper()}{what[1:]}. Joins the mission's bus as the operator, "
        "waits until whoever acts on it is there, sends control/" + name + " and leaves.",
    )
    where = p.add_mutually_exclusive_group(required=True)
    where.add_argument("--mission", metavar="FILE", help="mission file (TOML)")
    where.add_argument(
        "--run",
        type=Path,
        metavar="RUN_DIR",
        help="a run directory: its meta.json names the mission file and the endpoints "
        "mission control was on (used unless --listen or --connect is given)",
    )
    p.add_argument("--reason", default="", metavar="TEXT", help="why (recorded with it)")
    join_timeout_option(p, JOIN_TIMEOUT, "reach the bus and see whom the command is for")
    bus_options(p, "client")
    p.set_defaults(handler=lambda args: tell(args, whom, name, p.prog, answered))
    return p


def tell(args: argparse.Namespace, whom: Whom, name: str, prog: str, answered: bool) -> int:
    """Join as the operator, wait for any of ``whom``'s tokens, put ``control/<name>``."""
    mission = _mission(args, prog)
    if mission is None:
        return EXIT_INVALID
    robot = getattr(args, "robot", None)
    if robot is not None and robot not in {r.id for r in mission.robots}:
        robots = ", ".join(r.id for r in mission.robots)
        print(
            f"{prog}: mission {mission.id} has no robot {robot!r} (its robots: {robots})",
            file=sys.stderr,
        )
        return EXIT_INVALID
    task = getattr(args, "task", None)
    if task is not None and task not in {t.id for t in mission.tasks}:
        tasks = ", ".join(t.id for t in mission.tasks)
        print(f"{prog}: task: expected one of {tasks}, found {task!r}", file=sys.stderr)
        return EXIT_INVALID
    try:
        config = bus_config(args, mission, OPERATOR_ID)
        bus = Bus(Keys(mission.id), config)
    except ValueError as exc:
        print(f"{prog}: {exc}", file=sys.stderr)
        return EXIT_INVALID
    except BusRefused as exc:
        print(f"{prog}: {exc}", file=sys.stderr)
        return EXIT_FAILED
    wanted = set(whom(args, mission))
    with bus:
        bus.watch_liveliness(bus.keys.alive())  # those present now included
        deadline = time.monotonic() + args.join_timeout
        while (left := deadline - time.monotonic()) > 0:
            got = bus.poll(left)
            if got is not None and got.kind == "alive" and got.alive and got.ident in wanted:
                break
        else:
            print(
                f"{prog}: {' or '.join(sorted(wanted))} not on the bus within "
                f"{args.join_timeout:g} s; nothing sent",
                file=sys.stderr,
            )
            return EXIT_FAILED
        if answered:
            bus.subscribe(bus.keys.control("reply"))
        message = Control(sender=OPERATOR_ID, t=0.0, reason=args.reason, robot=robot, task=task)
        bus.put(bus.keys.control(name), message)
        if answered:
            return _answer(bus, prog, name, task, args.join_timeout)
    print(f"{prog}: sent control/{name}" + (f" for {robot or task}" if robot or task else ""))
    return EXIT_OK


def _answer(bus: Bus, prog: str, name: str, task: str | None, timeout: float) -> int:
    """Mission control's reply to a command about ``task``: 0 accepted, 2 refused, 1 none."""
    deadline = time.monotonic() + timeout
    while (left := deadline - time.monotonic()) > 0:
        got = bus.poll(left)
        if got is None or got.kind != "control" or got.ident != "reply":
            continue
        if got.message.task != task:
            continue
        if got.message.reason == ACCEPTED:
            print(f"{prog}: sent control/{name} for {task}: accepted")
            return EXIT_OK
        print(f"{prog}: refused: {got.message.reason}", file=sys.stderr)
        return EXIT_INVALID
    print(f"{prog}: sent control/{name}; no answer within {timeout:g} s", file=sys.stderr)
    return EXIT_FAILED


def _mission(args: argparse.Namespace, prog: str) -> Mission | None:
    """The mission of ``--mission``, or of ``--run``'s meta.json (its endpoints: --connect)."""
    if args.run is None:
        return load(args.mission)
    try:
        meta = read_meta(args.run)
        file = meta["mission_file"]
    except (OSError, ValueError, KeyError, TypeError) as exc:
        print(f"{prog}: --run {args.run}: no meta.json naming a mission ({exc})", file=sys.stderr)
        return None
    if not args.listen and not args.connect:
        args.connect = list(meta.get("endpoints") or [])
    return load(str(file))
