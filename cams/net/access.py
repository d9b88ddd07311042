"""Zenoh configurations from a security directory: mutual TLS or user/password, and the ACL.

Mission control is the zenoh router every robot connects to, so it enforces the
access-control list generated from the mission (:func:`acl`): robot X may
publish only under ``robot/X/`` and hold only the ``alive/X`` token, mission
control only ``clock``, ``view``, ``control/start|end|contact|beat|reply|tasks``,
every robot's ``admit`` and ``event`` (``robot_failed``, ``collision``) and ``alive/control``,
the ``operator`` only ``control/pause|resume|abort|fault|release|stop|cancel`` and
``control/add|forfeit|priority|finish|decommission|recommission|close|open|limit``; everyone
may subscribe.
Everything else is denied. Progress travels under the holder's own key space
(``robot/<id>/progress/<task>``, schema version 2) so that this list can say it.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from cams.net.credentials import CONTROL_ID, OPERATOR_ID, SecurityDir

#: The control commands each non-robot identity may publish.
COMMANDS = {
    CONTROL_ID: ("start", "end", "contact", "beat", "reply", "tasks"),
    OPERATOR_ID: ("pause", "resume", "abort", "fault", "release", "stop", "cancel")
    + ("add", "forfeit", "priority", "finish", "decommission", "recommission", "close", "open")
    + ("limit",),
}
_READ = ["declare_subscriber", "declare_liveliness_subscriber", "liveliness_query"]


def link_config(sec: SecurityDir, ident: str) -> dict[str, Any]:
    """The ``transport`` settings that make ``ident`` who it is on the wire."""
    who = sec.identity(ident)
    if sec.auth == "usrpwd":
        auth: dict[str, Any] = {"user": ident, "password": sec.password_of(ident)}
        if ident == CONTROL_ID:
            auth["dictionary_file"] = str(sec.dictionary)
        return {"auth": {"usrpwd": auth}}
    return {
        "link": {
            "tls": {
                "root_ca_certificate": str(sec.ca),
                "listen_private_key": str(who.key),
                "listen_certificate": str(who.cert),
                "connect_private_key": str(who.key),
                "connect_certificate": str(who.cert),
                "enable_mtls": True,
                "verify_name_on_connect": True,
            }
        }
    }


def acl(sec: SecurityDir, robots: list[str]) -> dict[str, Any]:
    """The ``access_control`` block of mission control's zenoh configuration."""
    prefix = f"cams/{sec.mission}"
    attribute = "usernames" if sec.auth == "usrpwd" else "cert_common_names"
    everyone = [i for i in (*robots, CONTROL_ID, OPERATOR_ID) if i in sec.identities]
    rules: list[dict[str, Any]] = [
        {
            "id": "read",
            "permission": "allow",
            "flows": ["ingress", "egress"],
            "messages": _READ,
            "key_exprs": [f"{prefix}/**"],
        },
        {  # what the router forwards to a subscriber: data and liveliness
            "id": "deliver",
            "permission": "allow",
            "flows": ["egress"],
            "messages": ["put", "liveliness_token"],
            "key_exprs": [f"{prefix}/**"],
        },
    ]
    subjects = [{"id": f"id:{i}", attribute: [i]} for i in everyone]
    policies = [
        {"id": "everyone", "rules": ["read", "deliver"], "subjects": [s["id"] for s in subjects]}
    ]
    for ident in everyone:
        if ident in robots:
            own = [f"{prefix}/robot/{ident}/**"]
        else:
            own = [f"{prefix}/control/{c}" for c in COMMANDS[ident]]
            if ident == CONTROL_ID:  # the clock, views, re-admissions (issue 14), its events
                own += [f"{prefix}/clock", f"{prefix}/view", f"{prefix}/robot/*/admit"]
                own += [f"{prefix}/robot/*/event"]  # robot_failed, collision
        rules.append(_publish(f"publish:{ident}", own))
        rules.append(
            {
                "id": f"alive:{ident}",
                "permission": "allow",
                "flows": ["ingress"],
                "messages": ["liveliness_token"],
                "key_exprs": [f"{prefix}/alive/{ident}"],
            }
        )
        policies.append(
            {
                "id": f"own:{ident}",
                "rules": [f"publish:{ident}", f"alive:{ident}"],
                "subjects": [f"id:{ident}"],
            }
        )
    return {
        "enabled": True,
        "default_permission": "deny",
        "rules": rules,
        "subjects": subjects,
        "policies": policies,
    }


def _publish(rule_id: str, key_exprs: list[str]) -> dict[str, Any]:
    return {
        "id": rule_id,
        "permission": "allow",
        "flows": ["ingress"],
        "messages": ["put"],
        "key_exprs": key_exprs,
    }


def zenoh_settings(sec: SecurityDir, ident: str, robots: list[str]) -> dict[str, Any]:
    """Everything security adds to ``ident``'s zenoh configuration (control: with the ACL)."""
    settings: dict[str, Any] = {"transport": link_config(sec, ident)}
    if ident == CONTROL_ID:
        settings["access_control"] = acl(sec, robots)
    return settings


def write_configs(sec: SecurityDir, robots: list[str], endpoint: str | None) -> list[Path]:
    """``zenoh/<id>.json5`` per identity and ``acl.json5``, for zenoh clients outside CAMS.

    CAMS processes build the same settings from the directory itself, so these
    files are for other tools (``zenohd -c``, a zenoh client in another language).
    """
    out = sec.root / "zenoh"
    out.mkdir(exist_ok=True)
    written = []
    for ident in sec.identities:
        conf: dict[str, Any] = {
            "mode": "router" if ident == CONTROL_ID else "client",
            "scouting": {"multicast": {"enabled": False}},
            **zenoh_settings(sec, ident, robots),
        }
        if endpoint:
            conf["listen" if ident == CONTROL_ID else "connect"] = {"endpoints": [endpoint]}
        path = out / f"{ident}.json5"
        path.write_text(json.dumps(conf, indent=2) + "\n")
        path.chmod(0o600)  # a usrpwd configuration holds the password
        written.append(path)
    path = sec.root / "acl.json5"
    path.write_text(json.dumps({"access_control": acl(sec, robots)}, indent=2) + "\n")
    written.append(path)
    for stale in out.glob("*.json5"):
        if stale.stem not in sec.identities:
            stale.unlink()
    return written
