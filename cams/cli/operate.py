"""The operator's verbs: ``cams pause|resume|stop|release|task|fleet|zone ...|mission end``.

Each joins a running mission's bus as the operator and calls one of the plain
functions of :mod:`cams.runtime.commands` (which a console calls too). Which
mission: ``--mission FILE``, or ``--run RUN_DIR``, whose ``meta.json`` names the
mission file and the endpoints mission control was on. A verb is one :func:`verb`
call, so every one takes the same options and ends the same way:

* said (pause, resume, stop, release): 0 sent, 1 nobody to hear it within ``--join-timeout``;
* answered by mission control (``cams task cancel|add|forfeit|priority``, ``cams fleet
  decommission|recommission``, ``cams zone close|limit|open``, ``cams mission end``): 0
  accepted, 2 refused (its reason on stderr), 1 no answer;
* ``cams task list``: mission control's view of every task; 1 when none came;

and 2 for bad arguments (one line saying which).
"""

from __future__ import annotations

import argparse
import math
import sys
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
from cams.net.messages import View
from cams.net.record import read_meta
from cams.runtime.commands import order, say, view
from cams.runtime.orders import FINISH, REASSIGN

JOIN_TIMEOUT = 30.0  # wall seconds to reach the bus and see whom a command is for
TASKS_BYTES = 1_000_000  # the largest ``cams task add --file`` (Control.tasks)
SAY, ORDER, LIST = "say", "order", "list"  # how a verb ends: sent, answered, shown

#: Whom a verb waits for on the bus: ids, any of whose tokens will do.
Whom = Callable[[argparse.Namespace, Mission], Sequence[str]]


def add_operator_verbs(sub: argparse._SubParsersAction) -> None:
    """Add every operator verb to the sub-commands."""
    verb(sub, "pause", "pause the mission: every robot stops and holds until cams resume")
    verb(sub, "resume", "end a pause: the robots drive on")
    for name, what in (
        ("stop", "all-stop: the robot stops within one tick and holds until cams release"),
        ("release", "let a robot stopped, or held for a lost link, drive on"),
    ):
        p = verb(sub, name, what, whom=_robots)
        which = p.add_mutually_exclusive_group(required=True)
        which.add_argument("robot", nargs="?", metavar="ROBOT", help="the robot's id")
        which.add_argument("--all", action="store_true", help="every robot of the mission")
    tasks = command(sub, "task", help="change a running mission's tasks").add_subparsers(
        dest="action", required=True, metavar="ACTION"
    )
    for name, what in (
        ("cancel", "cancel a task: its holder stops it, nobody takes it up, its dependents fail"),
        ("forfeit", "the holder lets its task go; a teammate takes it over, resuming it"),
        ("priority", "set a task's priority (higher first)"),
    ):
        p = verb(tasks, name, what, ends=ORDER)
        p.add_argument("task", metavar="ID", help="the task's id")
        if name == "priority":
            p.add_argument("priority", type=int, metavar="N", help="its priority (0: default)")
    p = verb(tasks, "add", "dispatch tasks ([[tasks]] tables) into the running mission", ends=ORDER)
    p.add_argument("--file", required=True, type=Path, metavar="TASK.toml", help="the tasks")
    verb(
        tasks,
        "list",
        "every task's state, progress and holder, as mission control has it",
        ends=LIST,
    )
    fleet = command(sub, "fleet", help="take robots out of service and back").add_subparsers(
        dest="action", required=True, metavar="ACTION"
    )
    for name, what in (
        ("decommission", "take a robot out of service: it takes no more tasks"),
        ("recommission", "take a robot back into service"),
    ):
        p = verb(fleet, name, what, ends=ORDER)
        p.add_argument("robot", metavar="ROBOT", help="the robot's id")
        if name == "decommission":
            how = p.add_mutually_exclusive_group()
            how.add_argument(
                "--reassign",
                dest="service",
                action="store_const",
                const=REASSIGN,
                help="it drops its task, which a teammate takes over (the default)",
            )
            how.add_argument(
                "--finish",
                dest="service",
                action="store_const",
                const=FINISH,
                help="it finishes the task it holds, then takes no more",
            )
    zones = command(
        sub, "zone", help="close, speed-limit and open areas of a running mission"
    ).add_subparsers(dest="action", required=True, metavar="ACTION")
    for name, what in (
        ("close", "close an area: every robot's map forbids it, robots replan"),
        ("limit", "limit the speed in an area: every robot's reference capped there"),
    ):
        p = verb(zones, name, what, ends=ORDER)
        p.add_argument("zone", metavar="ID", help="the zone's id (new)")
        p.add_argument(
            "--polygon",
            required=True,
            nargs="+",
            type=_corner,
            metavar="X,Y",
            help="its corners, world metres (at least 3, no two edges crossing, on the terrain)",
        )
    p.add_argument(
        "--speed",
        required=True,
        type=_speed,
        metavar="V",
        help="the cap, m/s: in (0, v_max] of the mission's fastest robot model",
    )
    p = verb(zones, "open", "open an area closed or speed-limited before", ends=ORDER)
    p.add_argument("zone", metavar="ID", help="the zone's id")
    missions = command(sub, "mission", help="end a running open mission").add_subparsers(
        dest="action", required=True, metavar="ACTION"
    )
    verb(missions, "end", 'end an open mission ([mission] end = "open")', ends=ORDER, key="finish")


def _corner(text: str) -> list[float]:
    """``--polygon``'s ``X,Y``: a corner in world metres."""
    try:
        x, y = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected X,Y (metres), found {text!r}") from None
    if not all(math.isfinite(v) for v in (x, y)):
        raise argparse.ArgumentTypeError(f"expected finite X,Y, found {text!r}")
    return [x, y]


def _speed(text: str) -> float:
    """``--speed``'s ``V``: a finite number of m/s (mission control judges its range)."""
    try:
        v = float(text)
    except ValueError:
        v = math.nan
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"expected a speed in m/s, found {text!r}")
    return v


def _robots(args: argparse.Namespace, mission: Mission) -> list[str]:
    """The robot a command names, or every robot of the mission."""
    return [args.robot] if args.robot else [r.id for r in mission.robots]


def verb(
    sub: argparse._SubParsersAction,
    name: str,
    what: str,
    whom: Whom = lambda args, mission: [CONTROL_ID],
    ends: str = SAY,
    key: str | None = None,
) -> argparse.ArgumentParser:
    """Add the verb ``NAME``: say ``control/KEY`` (``KEY``: ``NAME``) once ``whom`` is there.

    ``ends``: :data:`SAY` (nobody answers), :data:`ORDER` (mission control answers on
    ``control/reply``) or :data:`LIST` (nothing said: mission control's view shown).
    """
    key = key or name
    does = "reads mission control's view" if ends == LIST else f"sends control/{key}"
    p = command(
        sub,
        name,
        help=what,
        description=f"{what[0].upper()}{what[1:]}. Joins the mission's bus as the operator, "
        f"waits until whoever acts on it is there, {does} and leaves.",
    )
    mission_options(p, "--listen or --connect")
    if ends != LIST:
        p.add_argument("--reason", default="", metavar="TEXT", help="why (recorded with it)")
    join_timeout_option(p, JOIN_TIMEOUT, "reach the bus and see whom the command is for")
    bus_options(p, "client")
    p.set_defaults(handler=lambda args: tell(args, whom, key, p.prog, ends))
    return p


def tell(args: argparse.Namespace, whom: Whom, key: str, prog: str, ends: str) -> int:
    """Join as the operator and carry out one verb (see :func:`verb`)."""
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
    text = None
    if getattr(args, "file", None) is not None and (text := _tasks_file(args.file, prog)) is None:
        return EXIT_INVALID
    try:
        bus = Bus(Keys(mission.id), bus_config(args, mission, OPERATOR_ID))
    except ValueError as exc:
        print(f"{prog}: {exc}", file=sys.stderr)
        return EXIT_INVALID
    except BusRefused as exc:
        print(f"{prog}: {exc}", file=sys.stderr)
        return EXIT_FAILED
    with bus:
        if ends == LIST:
            return _show(view(bus, args.join_timeout), prog, args.join_timeout)
        if ends == SAY:
            wanted = whom(args, mission)
            if not say(
                bus, key, wanted, robot=robot, reason=args.reason, timeout=args.join_timeout
            ):
                print(
                    f"{prog}: {' or '.join(sorted(wanted))} not on the bus within "
                    f"{args.join_timeout:g} s; nothing sent",
                    file=sys.stderr,
                )
                return EXIT_FAILED
            print(f"{prog}: sent control/{key}" + (f" for {robot}" if robot else ""))
            return EXIT_OK
        task = getattr(args, "task", None)
        priority = getattr(args, "priority", None)
        reply = order(
            bus,
            key,
            task=task,
            tasks=text,
            priority=priority,
            robot=robot,
            mode=getattr(args, "service", None),
            zone=getattr(args, "zone", None),
            polygon=getattr(args, "polygon", None),
            speed=getattr(args, "speed", None),
            reason=args.reason,
            timeout=args.join_timeout,
        )
    if reply.accepted:
        about = task or robot or getattr(args, "zone", None)
        print(f"{prog}: sent control/{key}" + (f" for {about}" if about else "") + ": accepted")
        return EXIT_OK
    print(
        f"{prog}: " + ("refused: " if reply.accepted is False else "") + reply.reason,
        file=sys.stderr,
    )
    return EXIT_INVALID if reply.accepted is False else EXIT_FAILED


def _tasks_file(path: Path, prog: str) -> str | None:
    """The text of ``cams task add --file``, or None after saying why it cannot be read."""
    try:
        with open(path, "rb") as fh:
            raw = fh.read(TASKS_BYTES + 1)
        if len(raw) > TASKS_BYTES:
            raise ValueError(f"expected at most {TASKS_BYTES} bytes, found more")
        return raw.decode("utf-8")
    except (OSError, ValueError) as exc:  # UnicodeDecodeError is a ValueError
        why = exc.strerror if isinstance(exc, OSError) and exc.strerror else exc
        print(f"{prog}: --file {path}: cannot read the tasks: {why}", file=sys.stderr)
        return None


def _show(seen: View | None, prog: str, timeout: float) -> int:
    """``cams task list``: one line a task, from mission control's view."""
    if seen is None:
        print(f"{prog}: no view from mission control within {timeout:g} s", file=sys.stderr)
        return EXIT_FAILED
    print(f"t={seen.t:.1f} s")
    print(f"{'task':<20} {'state':<10} {'priority':>8} {'progress':>8}  holder")
    for tid, t in seen.tasks.items():
        print(f"{tid:<20} {t.state:<10} {t.priority:>8} {t.progress:>8.3f}  {t.holder or '-'}")
    return EXIT_OK


def mission_options(p: argparse.ArgumentParser, unless: str) -> None:
    """``--mission FILE`` or ``--run RUN_DIR``: which mission (read by :func:`_mission`)."""
    where = p.add_mutually_exclusive_group(required=True)
    where.add_argument("--mission", metavar="FILE", help="mission file (TOML)")
    where.add_argument(
        "--run",
        type=Path,
        metavar="RUN_DIR",
        help="a run directory: its meta.json names the mission file and the endpoints "
        f"mission control was on (used unless {unless} is given)",
    )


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
