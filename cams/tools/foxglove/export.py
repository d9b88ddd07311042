"""``cams export RUN_DIR --mcap FILE``: a recorded run as MCAP, with the live view's channels.

The recording is read in the order it was received and every message goes
through the same :class:`~cams.tools.foxglove.channels.SceneWriter` as the live
server, with a pose per recorded state. Malformed payloads stay out of the file
(the recording keeps them); a torn tail of a crashed run ends the export there.
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import foxglove

from cams.config.mission import Mission
from cams.net import messages
from cams.net.bus import Keys
from cams.net.messages import MalformedMessage, Message
from cams.net.record import LOG, read_meta, read_recording
from cams.tools.foxglove.channels import SceneWriter
from cams.tools.run import ReportError, mission_of_run


@dataclass(frozen=True)
class Exported:
    """What an export wrote."""

    path: Path
    messages: int  # recorded messages taken in
    malformed: int  # recorded payloads that did not decode (left out)
    sim_time: float  # newest simulated time in the recording


def recorded_mission(run_dir: Path) -> Mission:
    """The mission of a run directory.

    Raises:
        ReportError: no readable meta.json, or its mission file is missing or invalid.
    """
    try:
        meta = read_meta(run_dir)
    except (OSError, json.JSONDecodeError) as exc:
        raise ReportError(f"{run_dir}: not a run directory (meta.json: {exc})") from None
    return mission_of_run(run_dir, meta)


def decoded(run_dir: Path, keys: Keys, counts: dict[str, int]) -> Iterator[tuple[Message, str]]:
    """(message, the key's last chunk) of every recorded payload that decodes, in order.

    ``counts["malformed"]`` is raised for each one that does not.
    """
    for rec in read_recording(run_dir):
        if rec.payload is None:
            continue
        msg = decode(keys, rec.key, rec.payload)
        if msg is None:
            counts["malformed"] += 1
            continue
        yield msg, rec.key.rsplit("/", 1)[-1]


def decode(keys: Keys, key: str, payload: bytes) -> Message | None:
    """One payload under its key, or None if the key is foreign or the payload malformed."""
    try:
        kind, _ = keys.kind_of(key)
        return messages.decode(kind, payload)
    except (ValueError, MalformedMessage):
        return None


def export_mcap(run_dir: str | Path, path: str | Path) -> Exported:
    """Write the run in ``run_dir`` to the MCAP file ``path`` (which must not exist).

    Raises:
        ReportError: not a run directory, its mission is missing, or ``path`` exists.
    """
    run_dir, path = Path(run_dir), Path(path)
    mission = recorded_mission(run_dir)
    if path.exists():
        raise ReportError(f"{path}: already exists; remove it or name another file")
    if not path.parent.is_dir():
        raise ReportError(f"{path}: no such directory {str(path.parent)!r}")
    if not (run_dir / LOG).is_file():
        raise ReportError(f"{run_dir}: no recording ({LOG}) in this directory")
    context = foxglove.Context()
    counts = {"malformed": 0, "messages": 0}
    with foxglove.open_mcap(path, context=context):
        writer = SceneWriter(mission, context, every_state=True)
        writer.static(0.0)
        for msg, ident in decoded(run_dir, Keys(mission.id), counts):
            counts["messages"] += 1
            writer.feed(msg, ident)
        writer.flush(final=True)
    return Exported(path, counts["messages"], counts["malformed"], writer.t)
