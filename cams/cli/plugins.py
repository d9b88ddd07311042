"""Sub-commands about behaviour plug-ins: ``behaviors`` (what is installed), ``new-behavior``."""

from __future__ import annotations

import argparse
import inspect
import sys
import textwrap
from pathlib import Path

from cams.cli.common import EXIT_FAILED, EXIT_INVALID, EXIT_OK, command
from cams.config.params import capabilities_of, params_of
from cams.config.registry import Installed, discover
from cams.config.schema import FieldInfo, field_table
from cams.config.tasks import unknown_behavior


def _field_line(f: FieldInfo, full: bool) -> str:
    default = "required" if f.default is None else f"default {f.default}"
    extra = f", {f.constraints}" if full and f.constraints else ""
    doc = f": {f.doc}" if f.doc else ""
    return f"{f.key} ({f.type}, {default}{extra}){doc}"


def describe(b: Installed, *, full: bool = False) -> list[str]:
    """The lines ``cams behaviors`` prints for one behaviour."""
    lines = [f"{b.name}  ({b.package} {b.version}, {b.target})"]
    if b.cls is None:
        return [*lines, f"  cannot be loaded: {b.error}"]
    cls = b.cls
    doc = inspect.getdoc(cls) or ""
    if full and doc:
        lines += [textwrap.indent(doc, "  "), ""]
    elif doc:
        lines.append(f"  {doc.splitlines()[0]}")
    requires, accepts = tuple(getattr(cls, "requires", ())), tuple(getattr(cls, "accepts", ()))
    if requires or accepts or full:
        where = [f"requires {k}" for k in requires] + [f"accepts {k}" for k in accepts]
        lines.append(f"  task locations: {', '.join(where) or 'none'}")
    params = field_table(params_of(cls))
    lines.append("  parameters ([tasks.params]):" if params else "  parameters: none")
    lines += [f"    {_field_line(f, full)}" for f in params]
    capabilities = capabilities_of(cls)
    lines.append(
        "  capabilities (robot [capabilities]):" if capabilities else "  capabilities: none"
    )
    for name, schema in capabilities.items():
        rows = field_table(schema)
        lines.append(
            f"    {name} = {{ {', '.join(f.key for f in rows)} }}" if rows else f"    {name} = {{}}"
        )
        lines += [f"      {_field_line(f, full)}" for f in rows]
    return lines


def cmd_behaviors(args: argparse.Namespace) -> int:
    """List every installed behaviour, or print one in full."""
    found = discover()
    if args.name is None:
        if not found:
            print("no behaviours installed (entry-point group cams.behaviors)")
        for i, b in enumerate(found):
            print(("\n" if i else "") + "\n".join(describe(b)))
        return EXIT_OK
    match = [b for b in found if b.name == args.name]
    if not match:
        print(
            f"cams behaviors: {unknown_behavior(args.name, [b.name for b in found])}",
            file=sys.stderr,
        )
        return EXIT_INVALID
    print("\n".join(describe(match[0], full=True)))
    return EXIT_OK if match[0].cls is not None else EXIT_FAILED


def add_behaviors(sub: argparse._SubParsersAction) -> None:
    """Add ``cams behaviors`` to the sub-commands."""
    p = command(
        sub,
        "behaviors",
        help="list the installed behaviours: package, parameters, capabilities",
        description="List every behaviour registered in the cams.behaviors entry-point "
        "group: the package and version that brings it, the task parameters it takes "
        "(type, default, doc) and the robot capabilities it needs. A plug-in that fails "
        "to import is listed with its error. With NAME, print that one in full.",
    )
    p.add_argument("name", nargs="?", metavar="NAME", help="one behaviour, in full")
    p.set_defaults(handler=cmd_behaviors)


def cmd_new_behavior(args: argparse.Namespace) -> int:
    """Write a plug-in package for a new behaviour."""
    from cams.tools.scaffold import ScaffoldError, pip_target, write_plugin

    try:
        root = write_plugin(args.name, args.dir)
    except ScaffoldError as exc:
        print(f"cams new-behavior: {exc}", file=sys.stderr)
        return EXIT_INVALID
    print(f"wrote plug-in package {root}/ for behaviour {args.name!r}")
    print(f"  pip install {pip_target(root)}   then   cams behaviors {args.name}")
    return EXIT_OK


def add_new_behavior(sub: argparse._SubParsersAction) -> None:
    """Add ``cams new-behavior`` to the sub-commands."""
    p = command(
        sub,
        "new-behavior",
        help="write a new behaviour plug-in package to start from",
        description="Write a complete plug-in package: a pyproject with the cams.behaviors "
        "entry point, a behaviour that drives to its site with the stable API (one "
        "parameter, one capability with a validation check), a robot file with that "
        "capability, a one-robot mission, tests (cams.testing's real planner and body, "
        "the check's refusal, and cams run) and a README. It installs with pip install "
        "./DIR and passes as written.",
    )
    p.add_argument("name", metavar="NAME", help="behaviour name (lowercase identifier)")
    p.add_argument(
        "dir", nargs="?", type=Path, metavar="DIR", help="where to write it (default cams-NAME)"
    )
    p.set_defaults(handler=cmd_new_behavior)
