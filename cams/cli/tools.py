"""Sub-commands that run one part alone: ``cams plan`` (PP), ``cams motivation`` (ALLIANCE)."""

from __future__ import annotations

import argparse
import math
import re
import sys
from collections.abc import Callable
from pathlib import Path

from cams.cli.common import (
    EXIT_INVALID,
    EXIT_MISSED,
    EXIT_OK,
    EXIT_UNREACHABLE,
    command,
    print_problems,
)
from cams.config.mission import load_mission
from cams.config.schema import ValidationError


def _failure(text: str) -> tuple[str, float]:
    """``ROBOT@SECONDS`` of ``--fail``."""
    robot, sep, when = text.rpartition("@")
    try:
        if not sep or not robot:
            raise ValueError
        return robot, float(when)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected ROBOT@SECONDS, found {text!r}") from None


def cmd_motivation(args: argparse.Namespace) -> int:
    """Run a mission's ALLIANCE engines alone and write the motivation figure."""
    from cams.tools.motivation import motivation_of_mission  # matplotlib only when asked for

    try:
        out = motivation_of_mission(
            args.mission,
            args.output,
            until=args.until,
            fail_at=dict(args.fail),
            liveliness=args.liveliness,
        )
    except ValidationError as exc:
        print_problems(args.mission, exc)
        return EXIT_INVALID
    except ValueError as exc:
        print(f"cams motivation: {exc}", file=sys.stderr)
        return EXIT_INVALID
    print(f"wrote {out}")
    return EXIT_OK


def add_motivation(sub: argparse._SubParsersAction) -> None:
    """Add ``cams motivation`` to the sub-commands."""
    p = command(
        sub,
        "motivation",
        help="plot ALLIANCE motivation over time per robot and behaviour set (PNG)",
        description="Run the mission's ALLIANCE engines on their own (abstract task durations, "
        "no bus, no physics) and plot each robot's motivation per behaviour set with the "
        "threshold theta and the active set, as in Parker's papers.",
    )
    p.add_argument("mission", metavar="MISSION", help="mission file (TOML)")
    p.add_argument(
        "-o",
        "--output",
        default="motivation.png",
        metavar="PNG",
        help="figure to write (default: %(default)s)",
    )
    p.add_argument(
        "--until",
        type=float,
        default=None,
        metavar="SECONDS",
        help="simulated time to run (default: the mission's time_limit)",
    )
    p.add_argument(
        "--fail",
        type=_failure,
        action="append",
        default=[],
        metavar="ROBOT@SECONDS",
        help="the robot falls silent at that time (repeatable), to show a takeover",
    )
    p.add_argument(
        "--liveliness",
        action="store_true",
        help="teammates also learn of a failure at once (liveliness token lost)",
    )
    p.set_defaults(handler=cmd_motivation)


def _numbers(count: tuple[int, ...], what: str) -> Callable[[str], tuple[float, ...]]:
    """Argument type: comma-separated numbers, as many as one of ``count``."""

    def parse(text: str) -> tuple[float, ...]:
        try:
            values = tuple(float(v) for v in text.split(","))
        except ValueError:
            values = ()
        if len(values) not in count or not all(math.isfinite(v) for v in values):
            raise argparse.ArgumentTypeError(f"expected {what}, found {text!r}")
        return values

    return parse


def cmd_plan(args: argparse.Namespace) -> int:
    """Run one robot's plan → trajectory → tracking; write the files; print a summary."""
    from cams.planning import NoPath
    from cams.tools.plan_run import run_plan  # numba-compiled planners load only when needed

    try:
        mission = load_mission(args.mission)
        run = run_plan(
            mission,
            args.robot,
            args.to,
            Path(args.out),
            start=args.start,
            initial_error=args.initial_error,
        )
    except ValidationError as exc:
        print_problems(args.mission, exc)
        return EXIT_INVALID
    except NoPath as exc:
        print(f"cams plan: goal unreachable: {exc}", file=sys.stderr)
        return EXIT_UNREACHABLE
    except (KeyError, ValueError) as exc:
        print(f"cams plan: {exc.args[0] if exc.args else exc}", file=sys.stderr)
        return EXIT_INVALID
    distance, heading = run.final_error
    print(
        f"robot {args.robot}: {run.length:.2f} m in {run.duration:.2f} s, energy {run.energy:.0f} J"
    )
    print(
        f"  final error {distance * 100:.2f} cm, {math.degrees(heading):.2f} deg; "
        f"RMS lateral error {run.rms_lateral * 100:.2f} cm"
    )
    print(f"  {run.arrival.describe()}")
    print(f"  wrote {', '.join(str(f) for f in run.files)}")
    return EXIT_OK if run.arrival.status == "arrived" else EXIT_MISSED


def add_plan(sub: argparse._SubParsersAction) -> None:
    """Add ``cams plan`` to the sub-commands."""
    p = command(
        sub,
        "plan",
        help="plan, build and track one robot's trajectory; write path, trajectory and run",
        description="Run the PP pipeline for one robot on the mission's terrain: A* on its "
        "prior map, the smooth time-optimal trajectory, then tracking on the simulated body "
        "with the robot file's errors and noise. Writes path.csv (row,col,x,y), "
        "trajectory.csv (the table), samples.csv (reference at 100 Hz) and tracking.csv "
        "(the run at the control rate) to DIR. The run lasts until PP's goal checker "
        "decides: 'arrived' within the robot file's [tracking] goal_tolerance (exit 0), or "
        f"'missed' after its corrective attempts (exit {EXIT_MISSED}), with the residual.",
    )
    # "-0.6,0.4,2.5" is a value, not an option: argparse's own test takes only "-0.6" for a
    # number. No option of this parser starts with a digit, so "-" then a digit is a value.
    p._negative_number_matcher = re.compile(r"^-\.?\d")
    p.add_argument("mission", metavar="MISSION", help="mission file (TOML)")
    p.add_argument("--robot", required=True, metavar="ID", help="robot id in the mission")
    p.add_argument(
        "--to",
        required=True,
        type=_numbers((2, 3), "X,Y or X,Y,THETA"),
        metavar="X,Y[,THETA]",
        help="goal in metres (THETA in radians)",
    )
    p.add_argument(
        "--from",
        dest="start",
        type=_numbers((3,), "X,Y,THETA"),
        default=None,
        metavar="X,Y,THETA",
        help="start pose (default: the robot's start)",
    )
    p.add_argument(
        "--initial-error",
        type=_numbers((3,), "DX,DY,DTHETA"),
        default=(0.0, 0.0, 0.0),
        metavar="DX,DY,DTHETA",
        help="offset of the body from the start pose, m and radians (default 0)",
    )
    p.add_argument("--out", default=".", metavar="DIR", help="output folder (default: .)")
    p.set_defaults(handler=cmd_plan)
