"""A mission's credentials: a CA, and a key and certificate (CN = the id) per identity.

``cams secure init DIR --mission FILE`` writes them with :func:`issue`; the zenoh
configurations that use them are :mod:`cams.net.access`. Every robot of the
mission, mission control (``control``) and the ``operator`` get an identity.
Private keys and passwords are written 0600; an existing CA and identity are
kept, so running init again after adding a robot issues only the new one.
"""

from __future__ import annotations

import json
import os
import secrets
import shutil
from dataclasses import dataclass
from pathlib import Path

MANIFEST = "security.json"
OPERATOR_ID = "operator"
CONTROL_ID = "control"  # mission control's id: alive/control, Control.sender, its CN
AUTH_METHODS = ("mtls", "usrpwd")
VALID_DAYS = 825
#: Names every certificate answers to, so a loopback run verifies the router's name.
LOOPBACK_HOSTS = ("localhost", "127.0.0.1")


class SecurityError(ValueError):
    """A security directory that is missing, incomplete or for another mission."""


@dataclass(frozen=True)
class Identity:
    """Where one identity's files are in a security directory."""

    root: Path
    id: str

    @property
    def cert(self) -> Path:
        """Its certificate (PEM), signed by the directory's CA."""
        return self.root / self.id / "cert.pem"

    @property
    def key(self) -> Path:
        """Its private key (PEM, 0600)."""
        return self.root / self.id / "key.pem"

    @property
    def password(self) -> Path:
        """Its zenoh user/password secret (0600), for ``usrpwd`` sites."""
        return self.root / self.id / "password"


@dataclass(frozen=True)
class SecurityDir:
    """A security directory as ``cams secure init`` left it (see :func:`open_dir`)."""

    root: Path
    mission: str
    auth: str
    identities: tuple[str, ...]
    revoked: tuple[str, ...] = ()

    @property
    def ca(self) -> Path:
        """The CA certificate every process trusts."""
        return self.root / "ca.pem"

    @property
    def dictionary(self) -> Path:
        """``user:password`` lines mission control checks (``usrpwd``; 0600)."""
        return self.root / "passwords.txt"

    def identity(self, ident: str) -> Identity:
        """The files of ``ident``.

        Raises:
            SecurityError: ``ident`` has no credentials here (or was revoked).
        """
        if ident not in self.identities:
            why = "was revoked" if ident in self.revoked else "has no credentials"
            raise SecurityError(f"{self.root}: identity {ident!r} {why} (cams secure init)")
        found = Identity(self.root, ident)
        if not found.cert.is_file() or not found.key.is_file():
            raise SecurityError(f"{self.root}: {found.cert} or {found.key} is missing")
        return found

    def password_of(self, ident: str) -> str:
        """The zenoh password of ``ident``."""
        return self.identity(ident).password.read_text().strip()


def open_dir(root: Path, mission_id: str | None = None) -> SecurityDir:
    """Read a security directory's manifest, checking it is for ``mission_id``.

    Raises:
        SecurityError: no manifest, a broken one, or one for another mission.
    """
    path = Path(root) / MANIFEST
    try:
        data = json.loads(path.read_text())
        found = SecurityDir(
            Path(root).resolve(),
            str(data["mission"]),
            str(data["auth"]),
            tuple(data["identities"]),
            tuple(data.get("revoked", ())),
        )
    except FileNotFoundError:
        raise SecurityError(f"{path}: not found (create it with cams secure init)") from None
    except (ValueError, KeyError, TypeError) as exc:
        raise SecurityError(f"{path}: not a CAMS security manifest: {exc}") from None
    if mission_id is not None and found.mission != mission_id:
        raise SecurityError(f"{path}: mission: expected {mission_id!r}, found {found.mission!r}")
    return found


def issue(
    root: Path,
    mission_id: str,
    identities: list[str],
    *,
    auth: str = "mtls",
    hosts: tuple[str, ...] = (),
    revoke: tuple[str, ...] = (),
) -> SecurityDir:
    """Create or update a security directory: CA, then every identity not yet issued.

    ``hosts`` are extra names and addresses mission control's certificate answers
    to (its machine across the network). Identities in ``revoke`` lose their
    files and are never re-issued under this CA.
    """
    if auth not in AUTH_METHODS:
        raise SecurityError(f"auth: expected one of {', '.join(AUTH_METHODS)}, found {auth!r}")
    root = Path(root)
    root.mkdir(parents=True, exist_ok=True)
    old = open_dir(root) if (root / MANIFEST).is_file() else None
    if old is not None and old.mission != mission_id:
        raise SecurityError(
            f"{root / MANIFEST}: mission: expected {mission_id!r}, found {old.mission!r}"
        )
    revoked = tuple(sorted({*(old.revoked if old else ()), *revoke}))
    for ident in revoke:
        shutil.rmtree(root / ident, ignore_errors=True)
    from cams.net import certificates  # cryptography: only where credentials are made

    ca_cert, ca_key = root / "ca.pem", root / "ca.key"
    if not (ca_cert.is_file() and ca_key.is_file()):
        key, cert = certificates.new_ca(f"CAMS {mission_id} CA", VALID_DAYS)
        _secret(ca_key, key)
        ca_cert.write_bytes(cert)
    ca = ca_key.read_bytes(), ca_cert.read_bytes()
    names = tuple(dict.fromkeys((*LOOPBACK_HOSTS, *hosts)))
    active = [i for i in identities if i not in revoked]
    for ident in active:
        who = Identity(root, ident)
        if not who.cert.is_file() or not who.key.is_file():
            key, cert = certificates.new_leaf(ident, *ca, names, VALID_DAYS)
            _secret(who.key, key)
            who.cert.write_bytes(cert)
        if not who.password.is_file():
            _secret(who.password, secrets.token_urlsafe(24) + "\n")
    found = SecurityDir(root.resolve(), mission_id, auth, tuple(active), revoked)
    _secret(found.dictionary, "".join(f"{i}:{found.password_of(i)}\n" for i in active))
    manifest = {
        "mission": mission_id,
        "auth": auth,
        "identities": list(active),
        "revoked": list(revoked),
    }
    (root / MANIFEST).write_text(json.dumps(manifest, indent=2) + "\n")
    return found


def _secret(path: Path, text: str | bytes) -> None:
    """Write ``path`` readable by its owner only (0600), from its first byte."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "wb") as f:
        f.write(text.encode() if isinstance(text, str) else text)
    os.chmod(path, 0o600)  # an existing file keeps its old mode through O_CREAT
