"""``cams secure``: a mission's identities and permissions on the wire."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from cams.cli.common import EXIT_INVALID, EXIT_OK, command, load
from cams.net.access import write_configs
from cams.net.credentials import (
    AUTH_METHODS,
    CONTROL_ID,
    OPERATOR_ID,
    SecurityError,
    issue,
)


def cmd_init(args: argparse.Namespace) -> int:
    """Create or update a security directory for a mission."""
    mission = load(args.mission)
    if mission is None:
        return EXIT_INVALID
    robots = [r.id for r in mission.robots]
    clash = [r for r in robots if r in (CONTROL_ID, OPERATOR_ID)]
    if clash:
        print(
            f"cams secure init: {args.mission}: robots.id: expected an id other than "
            f"{CONTROL_ID!r} and {OPERATOR_ID!r}, found {clash[0]!r}",
            file=sys.stderr,
        )
        return EXIT_INVALID
    try:
        sec = issue(
            args.dir,
            mission.id,
            [*robots, CONTROL_ID, OPERATOR_ID],
            auth=args.auth,
            hosts=tuple(args.host),
            revoke=tuple(args.revoke),
        )
    except SecurityError as exc:
        print(f"cams secure init: {exc}", file=sys.stderr)
        return EXIT_INVALID
    written = write_configs(sec, robots, mission.file.bus.control)
    print(
        f"cams secure init: {sec.root}: mission {mission.id}, {sec.auth}, "
        f"identities {', '.join(sec.identities)}"
        + (f"; revoked {', '.join(sec.revoked)}" if sec.revoked else "")
    )
    for path in written:
        print(f"  {path}")
    return EXIT_OK


def add_secure(sub: argparse._SubParsersAction) -> None:
    """Add ``cams secure init`` to the sub-commands."""
    p = command(
        sub,
        "secure",
        help="create a mission's credentials and access-control list",
        description="Identities and permissions on the wire: a CA, a key and certificate per "
        "robot, mission control and the operator, and the zenoh configurations that use them.",
    )
    verbs = p.add_subparsers(dest="verb", metavar="VERB", required=True)
    init = command(
        verbs,
        "init",
        help="create or update a security directory",
        description="Write DIR/ca.pem (and its key), DIR/<id>/{cert,key}.pem (CN = id) and "
        "DIR/<id>/password per identity, DIR/passwords.txt, DIR/zenoh/<id>.json5 and "
        "DIR/acl.json5 generated from the mission. Private keys and passwords are 0600. "
        "Run it again after adding a robot: existing credentials are kept.",
    )
    init.add_argument("dir", type=Path, metavar="DIR", help="the security directory")
    init.add_argument("--mission", required=True, metavar="FILE", help="mission file (TOML)")
    init.add_argument(
        "--auth",
        choices=AUTH_METHODS,
        default="mtls",
        help="mtls: mutual TLS, identity = certificate CN (default); "
        "usrpwd: zenoh user/password on plain tcp",
    )
    init.add_argument(
        "--host",
        action="append",
        default=[],
        metavar="NAME",
        help="a name or address mission control's machine answers to (repeatable; "
        "localhost and 127.0.0.1 always)",
    )
    init.add_argument(
        "--revoke",
        action="append",
        default=[],
        metavar="ID",
        help="delete ID's credentials and never issue them again under this CA (repeatable)",
    )
    init.set_defaults(handler=cmd_init)
