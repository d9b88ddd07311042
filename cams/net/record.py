"""Run recording: every bus sample, as received, in a msgpack log that survives crashes.

A run directory holds ``meta.json`` (mission, schema version, start time, and at
the end the result and reason), ``bus.msgpack`` and ``summary.json``. The log is
a stream of msgpack arrays ``[received, key, payload, alive]``: wall-clock
receive time (s since the epoch), the key expression, the payload bytes exactly
as they travelled (malformed ones included, so nothing is lost) or nil for a
liveliness change, and for those true/false for a token appearing/going. The
file is flushed to the OS after every batch, so a crash of any process loses
nothing already written; a torn last record is skipped on reading.
"""

from __future__ import annotations

import json
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, BinaryIO

import msgpack
import msgspec

from cams.net import messages
from cams.net.bus import Bus, Keys
from cams.net.messages import MalformedMessage

LOG = "bus.msgpack"
META = "meta.json"
SUMMARY = "summary.json"


@dataclass(frozen=True)
class Record:
    """One recorded sample."""

    received: float
    key: str
    payload: bytes | None
    alive: bool | None


class Recorder:
    """Append-only writer of the bus log of one run."""

    def __init__(self, run_dir: Path, meta: dict[str, Any]):
        self.run_dir = Path(run_dir)
        self.run_dir.mkdir(parents=True, exist_ok=True)
        self.meta = {"schema_version": messages.SCHEMA_VERSION, "started": time.time(), **meta}
        self.write_meta()
        self._file: BinaryIO = open(self.run_dir / LOG, "ab")  # noqa: SIM115 (closed in close)
        self._packer = msgpack.Packer(use_bin_type=True)

    def write(self, received: float, key: str, payload: bytes | None, alive: bool | None) -> None:
        """Append one sample (buffered until :meth:`flush`)."""
        self._file.write(self._packer.pack([received, key, payload, alive]))

    def flush(self) -> None:
        """Hand everything written so far to the OS (survives a crash of this process)."""
        self._file.flush()

    def write_meta(self, **extra: Any) -> None:
        """(Re)write meta.json, adding ``extra`` keys (e.g. the result at the end)."""
        self.meta.update(extra)
        _write_json(self.run_dir / META, self.meta)

    def close(self) -> None:
        """Flush and close the log."""
        if not self._file.closed:
            self._file.flush()
            self._file.close()


def _write_json(path: Path, data: Any) -> None:
    """Write JSON atomically, so a reader never sees half a file."""
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(data, indent=2) + "\n")
    tmp.replace(path)


def write_summary(run_dir: Path, summary: dict[str, Any]) -> None:
    """Write ``summary.json`` atomically."""
    _write_json(Path(run_dir) / SUMMARY, summary)


def read_recording(run_dir: Path) -> Iterator[Record]:
    """Every complete record of a run's log, in order (a torn tail is ignored)."""
    path = Path(run_dir) / LOG
    if not path.is_file():
        raise FileNotFoundError(f"{run_dir}: no recording ({LOG}) in this directory")
    with open(path, "rb") as f:
        unpacker = msgpack.Unpacker(f, raw=False)
        while True:
            try:
                item = unpacker.unpack()
            except msgpack.OutOfData:
                return
            except (ValueError, msgpack.UnpackException):
                return  # a record torn by a crash mid-write: the rest is unreadable
            if isinstance(item, list) and len(item) == 4:
                yield Record(*item)


def read_meta(run_dir: Path) -> dict[str, Any]:
    """The run's meta.json."""
    meta: dict[str, Any] = json.loads((Path(run_dir) / META).read_text())
    return meta


def describe(record: Record, keys: Keys, t0: float) -> str:
    """One printable line: receive time since start, key, decoded payload."""
    head = f"{record.received - t0:10.4f}  {record.key}"
    if record.payload is None:
        return f"{head}  liveliness {'appeared' if record.alive else 'gone'}"
    try:
        kind, _ = keys.kind_of(record.key)
        message = messages.decode(kind, record.payload)
    except (ValueError, MalformedMessage) as exc:
        return f"{head}  MALFORMED ({len(record.payload)} bytes): {exc}"
    body = msgspec.structs.asdict(message)
    return f"{head}  {json.dumps(body, separators=(',', ':'))}"


def republish(run_dir: Path, bus: Bus, speed: float) -> int:
    """Put every recorded payload back on the bus at ``speed`` times its pace; the count."""
    wall0 = time.monotonic()
    t0 = None
    n = 0
    for record in read_recording(run_dir):
        if record.payload is None:
            continue
        t0 = record.received if t0 is None else t0
        if speed != float("inf"):
            delay = (record.received - t0) / speed - (time.monotonic() - wall0)
            if delay > 0:
                time.sleep(delay)  # pacing to the recorded timeline, not a wait for an event
        bus.put_raw(record.key, record.payload)
        n += 1
    return n
