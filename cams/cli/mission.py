"""The sub-commands that run or inspect a whole mission: validate, run, report, replay."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from cams.cli.common import (
    EXIT_FAILED,
    EXIT_INTERRUPTED,
    EXIT_INVALID,
    EXIT_OK,
    already_recorded,
    bus_options,
    check_security,
    command,
    count,
    join_timeout_option,
    load,
    lockstep_options,
    per_process,
    seconds,
    security_dir,
    speed,
    speed_options,
    wall_speed_refusal,
    zenoh_config_option,
)
from cams.cli.console import ConsoleChild, console_option, replay_console, unlistenable
from cams.cli.foxglove import foxglove_option, start_live
from cams.config.georef import frame_line
from cams.config.mission import Mission
from cams.config.traffic import traffic_mode
from cams.net.bus import CONTROL_ID, BusConfig, BusRefused
from cams.net.record import unwritable
from cams.runtime.faults import KINDS, parse_fault, parse_kill
from cams.runtime.layout import check_faults, check_secure
from cams.team.learning import Performance


def _summary(mission: Mission) -> str:
    """One screen about a validated mission."""
    f = mission.file
    t = f.terrain
    x0, y0, x1, y1 = mission.extent
    source = f"generator {t.generator} {t.size[0]}x{t.size[1]}" if t.generator else t.file
    lines = [
        f"mission {mission.id}: seed {f.mission.seed}, time limit {f.mission.time_limit:g} s, "
        f"speed {f.mission.speed:g}x, tick {f.mission.tick:g} s",
        f"  terrain   {source}, x [{x0:.10g}, {x1:.10g}] m, y [{y0:.10g}, {y1:.10g}] m",
        *([f"  frame     {frame}"] if (frame := frame_line(t, mission.path.parent)) else []),
        f"  zones     {len(f.prohibited)} prohibited, {len(f.hidden_obstacles)} hidden obstacles",
        f"  planner   alpha1 {f.planner.alpha1:g}, alpha2 {f.planner.alpha2:g}, "
        f"epsilon {f.planner.epsilon:g} m, tau {f.planner.tau:g} m, delta {f.planner.delta:g} m",
        f"  robots    {len(f.robots)}",
    ]
    for r in f.robots:
        pose = ", ".join(f"{v:.10g}" for v in r.start)
        b = mission.models[r.model].battery
        charge = r.charge if r.charge is not None else 1
        battery = f"  battery {b.capacity:g} kJ at {charge:g}" if b else ""
        lines.append(
            f"    {r.id:<12} {r.model:<10} at ({pose})  sets: {', '.join(r.behaviors)}{battery}"
        )
    lines.append(f"  tasks     {len(f.tasks)}")
    for task in f.tasks:
        after = f"  after {', '.join(task.depends_on)}" if task.depends_on else ""
        lines.append(f"    {task.id:<16} {task.behavior:<15} work {task.work:g}{after}")
    if f.chargers:
        lines.append(f"  chargers  {len(f.chargers)}")
        for c in f.chargers:
            lines.append(f"    {c.id:<16} at ({c.at[0]:.10g}, {c.at[1]:.10g})  slots {c.slots}")
    return "\n".join(lines)


def cmd_validate(args: argparse.Namespace) -> int:
    """Validate each mission file; print a summary or every problem."""
    from cams.team.offline import phi_warnings  # plans paths: only for a valid mission

    status = EXIT_OK
    for i, path in enumerate(args.files):
        if i:
            print()
        mission = load(path, feasible=True)
        if mission is None:
            status = EXIT_INVALID
        else:
            print(f"{path}: valid")
            print(_summary(mission))
            for line in phi_warnings(mission):
                print(f"{path}: {line}")
    return status


def cmd_run(args: argparse.Namespace) -> int:
    """Launch control and every robot on this machine and supervise them."""
    from cams.runtime import launch

    if args.resume is not None and args.out is not None:
        print("cams run: --resume DIR is the run directory; drop --out", file=sys.stderr)
        return EXIT_INVALID
    meta = resumed_meta(args.resume) if args.resume is not None else {}
    if meta is None or (file := args.file or meta.get("mission_file")) is None:
        if meta is not None:
            print("cams run: give a mission FILE, or --resume RUN_DIR", file=sys.stderr)
        return EXIT_INVALID
    mission = load(file, feasible=True)
    if mission is None:
        return EXIT_INVALID
    if (why := wall_speed_refusal(mission, args.speed)) is not None:
        print(f"cams run: {why}", file=sys.stderr)
        return EXIT_INVALID
    if args.resume is not None and meta.get("mission") != mission.id:
        print(
            f"cams run: --resume {args.resume}: recorded mission {meta.get('mission')!r}, "
            f"not {mission.id!r} of {file}",
            file=sys.stderr,
        )
        return EXIT_INVALID
    try:
        traffic_mode()  # CAMS_TRAFFIC, which every process started reads: refused here first
        faults = [parse_kill(k) for k in args.kill] + [parse_fault(f) for f in args.fault]
        check_faults(mission, faults, args.routers)
        if args.learn:
            Performance.load(args.learn)  # a bad file is refused before anything starts
    except (KeyError, ValueError) as exc:
        print(f"cams run: {exc.args[0]}", file=sys.stderr)
        return EXIT_INVALID
    run_dir = args.resume or args.out or launch.default_run_dir(mission)
    passed = [
        f"--{name.replace('_', '-')}={value:g}"
        for name in ("ack_timeout", "rejoin_grace", "join_timeout")
        if (value := getattr(args, name)) is not None
    ]
    throwaway = args.secure == ""  # --secure without a directory
    secure = None if throwaway else security_dir(args, mission)
    try:
        check_secure(args.routers, secure is not None or throwaway)
        if args.zenoh_config is not None:
            BusConfig(zenoh_config=args.zenoh_config).endpoints()  # a readable file
        if secure is not None:
            check_security(secure, mission.id, CONTROL_ID, [])
    except ValueError as exc:
        print(f"cams run: {exc}", file=sys.stderr)
        return EXIT_INVALID
    if args.console and (why := unlistenable(args.console)) is not None:
        print(f"cams run: --console {why}", file=sys.stderr)
        return EXIT_INVALID
    live = start_live(args.foxglove, mission, "cams run") if args.foxglove else None
    if args.foxglove and live is None:
        return EXIT_INVALID
    console = ConsoleChild(mission, args.console, run_dir) if args.console else None
    if (
        why := unwritable(run_dir) or already_recorded(run_dir, bool(args.resume), "cams run")
    ) is not None:
        print(f"cams run: {why}", file=sys.stderr)
        if live is not None:
            live.close()
        return EXIT_INVALID
    try:
        outcome = launch.run(
            mission,
            speed=args.speed,
            run_dir=run_dir,
            faults=faults,
            quiet=args.quiet,
            watchers=[w for w in (live, console) if w is not None],
            secure=secure,
            throwaway=throwaway,
            zenoh_config=args.zenoh_config,
            learn=args.learn,
            control_args=passed,
            routers=args.routers,
            resume=bool(args.resume),
            robots_per_process=args.robots_per_process,
            ros2_sim=args.ros2_sim,
        )
    finally:
        if live is not None:
            live.close()
    code = {"succeeded": EXIT_OK, "interrupted": EXIT_INTERRUPTED}.get(outcome, EXIT_FAILED)
    if args.report:
        code = max(code, cmd_report(argparse.Namespace(dir=run_dir)))
    return code


def resumed_meta(run_dir: Path) -> dict[str, Any] | None:
    """The meta.json of a run directory to resume (None: said why it has none)."""
    from cams.net.record import read_meta

    try:
        meta = read_meta(run_dir)
        if not isinstance(meta, dict):
            raise ValueError("not a JSON object")
        return meta
    except (OSError, ValueError) as exc:
        print(f"cams run: --resume {run_dir}: no readable meta.json ({exc})", file=sys.stderr)
        return None


def add_run(sub: argparse._SubParsersAction) -> None:
    """Add ``cams run`` to the sub-commands."""
    p = command(
        sub,
        "run",
        help="run a mission: control and one process per robot (or hosts of several)",
        description="Start mission control and one process per robot (or, with "
        "--robots-per-process, hosts of several) on this machine over loopback, "
        "supervise them, shut down cleanly at the end or on Ctrl-C, and print who did what.",
    )
    p.add_argument(
        "file", metavar="FILE", nargs="?", help="mission file (TOML; with --resume, optional)"
    )
    p.add_argument(
        "--out", type=Path, metavar="DIR", help="run directory (default runs/<mission>-<timestamp>)"
    )
    p.add_argument(
        "--resume",
        type=Path,
        metavar="RUN_DIR",
        help="carry on a run whose mission control died: control rebuilds the mission from "
        "RUN_DIR's recording and goes on from its last tick, fresh robot processes take up "
        "their last recorded states (FILE defaults to the one RUN_DIR was recorded from)",
    )
    p.add_argument(
        "--kill",
        action="append",
        default=[],
        metavar="ROBOT@SECONDS",
        help="shorthand of --fault ROBOT@SECONDS:kill (repeatable)",
    )
    p.add_argument(
        "--fault",
        action="append",
        default=[],
        metavar="ROBOT@SECONDS:KIND[:ARG]",
        help="inject a fault into that robot at that simulated time (repeatable); kinds: "
        + "; ".join(
            f"{k.name}" + (f":{k.arg}" if k.arg else "") + f" = {k.doc}" for k in KINDS.values()
        )
        + " (a robot in a shared host, --robots-per-process: kill ends its node alone, "
        "hang blocks it like freeze)",
    )
    p.add_argument("--quiet", action="store_true", help="no live progress view while it runs")
    lockstep_options(p, defaults=False)
    p.add_argument(
        "--join-timeout",
        type=seconds,
        metavar="S",
        help="wall seconds mission control waits for every robot to join before the mission "
        "fails (60; a big fleet starting on a loaded machine may need more)",
    )
    p.add_argument(
        "--secure",
        nargs="?",
        const="",
        metavar="DIR",
        help="mutual TLS and the access-control list with the credentials in DIR "
        "(cams secure init); without DIR, throwaway ones made in the run directory",
    )
    zenoh_config_option(p)
    p.add_argument(
        "--routers",
        type=count,
        default=1,
        metavar="N",
        help="routers on loopback: 1 = mission control is the router (default); N >= 2 = N "
        "'cams router' processes apart from control, linked to each other, that every process "
        "joins as a client (a fault may name router.1 .. router.N: kill or hang)",
    )
    p.add_argument(
        "--robots-per-process",
        type=per_process,
        default="auto",
        metavar="auto|N",
        help="robots to a process: auto = chosen for the fleet and this machine's cores "
        "(default; the first lines and meta.json say which: a process a robot for a small "
        "team or the field clock, else a 'cams host' a core); 1 = a 'cams robot' process each; "
        "N >= 2 = 'cams host' processes of N robots, each robot still with its own zenoh "
        "session and liveliness token (fewer processes: less memory, each message decoded "
        "once per host)",
    )
    p.add_argument(
        "--learn",
        type=Path,
        metavar="FILE",
        help="L-ALLIANCE learning file (JSON): start from its task-time ratios, add this run's",
    )
    p.add_argument(
        "--report",
        action="store_true",
        help="write the mission report (DIR/report/) at the end, as `cams report`",
    )
    p.add_argument(
        "--no-ros2-sim",
        dest="ros2_sim",
        action="store_false",
        help="start no 'cams ros2-sim' body for the robots on the ros2 driver: drive whatever "
        "ROS 2 robots answer at each robot's connect (real ones; see docs/drivers.md)",
    )
    foxglove_option(p)
    console_option(p, "the map, fleet, tasks and commands of the mission while it runs")
    speed_options(p)
    p.set_defaults(handler=cmd_run)


def cmd_report(args: argparse.Namespace) -> int:
    """Write a recorded run's report: figures and tables under RUN_DIR/report/."""
    from cams.tools.report import write_report  # matplotlib only when asked for
    from cams.tools.run import ReportError  # matplotlib only when asked for

    try:
        index = write_report(args.dir)
    except ReportError as exc:
        print(f"cams report: {exc}", file=sys.stderr)
        return EXIT_INVALID
    print(f"cams report: wrote {index}")
    return EXIT_OK


def add_report(sub: argparse._SubParsersAction) -> None:
    """Add ``cams report`` to the sub-commands."""
    p = command(
        sub,
        "report",
        help="write a run's report: terrain, motivation, timeline, tracking figures and tables",
        description="Read a recorded run (meta.json, bus.msgpack, summary.json) "
        "and write RUN_DIR/report/index.html and report.md with PNG figures. "
        "A run that crashed midway is reported from what was recorded.",
    )
    p.add_argument("dir", type=Path, metavar="RUN_DIR", help="run directory of `cams run`")
    p.set_defaults(handler=cmd_report)


def cmd_replay(args: argparse.Namespace) -> int:
    """Print a recording, or republish it on the bus."""
    from cams.net import record
    from cams.net.bus import Bus, Keys

    try:
        meta = record.read_meta(args.dir)
        records = record.read_recording(args.dir)
        keys = Keys(meta["mission"])
        if args.foxglove:
            return _replay_to_foxglove(args)
        if args.console:
            return replay_console(args.dir, args.console)
        if not args.publish:
            t0 = None
            for rec in records:
                t0 = rec.received if t0 is None else t0
                print(record.describe(rec, keys, t0))
            return EXIT_OK
        config = BusConfig(
            mode=args.mode or args.default_mode,
            listen=tuple(args.listen),
            connect=tuple(args.connect),
            multicast=bool(args.multicast),
            zenoh_config=args.zenoh_config,
            security=args.secure,
            identity=CONTROL_ID if args.secure else None,  # it stands in for the mission
            connect_timeout=args.join_timeout,
        )
        if args.secure:
            check_security(args.secure, meta["mission"], CONTROL_ID, config.endpoints())
    except (OSError, ValueError, KeyError) as exc:
        print(f"cams replay: {args.dir}: {exc}", file=sys.stderr)
        return EXIT_INVALID
    try:
        with Bus(keys, config) as bus:
            n = record.republish(args.dir, bus, args.speed or 1.0)
    except BusRefused as exc:
        print(f"cams replay: {exc}", file=sys.stderr)
        return EXIT_FAILED
    print(f"cams replay: republished {n} messages")
    return EXIT_OK


def _replay_to_foxglove(args: argparse.Namespace) -> int:
    """Serve a recording to Foxglove at its recorded pace (``cams replay DIR --foxglove``)."""
    from cams.tools.foxglove.export import recorded_mission
    from cams.tools.run import ReportError

    try:
        mission = recorded_mission(args.dir)
    except ReportError as exc:
        print(f"cams replay: {exc}", file=sys.stderr)
        return EXIT_INVALID
    live = start_live(args.foxglove, mission, "cams replay", every_state=True)
    if live is None:
        return EXIT_INVALID
    try:
        n = live.replay(args.dir, args.speed or 1.0)
    finally:
        live.close()
    print(f"cams replay: served {n} messages to Foxglove")
    return EXIT_OK


def add_replay(sub: argparse._SubParsersAction) -> None:
    """Add ``cams replay`` to the sub-commands."""
    p = command(
        sub,
        "replay",
        help="print a run's recording or republish it",
        description="Print every recorded bus message with its receive time, or "
        "put them back on the bus (--publish) at their recorded pace.",
    )
    p.add_argument("dir", type=Path, metavar="DIR", help="run directory")
    p.add_argument("--publish", action="store_true", help="republish instead of printing")
    p.add_argument("--speed", type=speed, metavar="X", help="pace factor or 'max' (1)")
    join_timeout_option(p, 60.0, "reach a --connect endpoint (with --publish)")
    foxglove_option(p)
    console_option(p, "the recording on a time slider, until Ctrl-C")
    bus_options(p, "peer")
    p.set_defaults(handler=cmd_replay)


def add_validate(sub: argparse._SubParsersAction) -> None:
    """Add ``cams validate`` to the sub-commands."""
    p = command(
        sub,
        "validate",
        help="check mission files and print a summary of each",
        description="Check mission files: every problem is reported at once, as "
        "FILE: key.path: what was expected, what was found; then start poses and "
        "task points are checked against each robot model's prior map.",
    )
    p.add_argument("files", nargs="+", metavar="FILE", help="mission file (TOML)")
    p.set_defaults(handler=cmd_validate)
