"""Run recording: every bus sample, as received, in a msgpack log that survives crashes.

A run directory holds ``meta.json`` (mission, schema version, start time, and at
the end the result and reason), ``bus.msgpack`` and ``summary.json``. The log is
a stream of msgpack arrays ``[received, key, payload, alive]``: wall-clock
receive time (s since the epoch), the key expression, the payload bytes exactly
as they travelled (malformed ones included, so nothing is lost) or nil for a
liveliness change, and for those true/false for a token appearing/going. The
file is flushed to the OS after every batch, so a crash of any process loses
nothing already written; a torn last record is skipped on reading.

A full disk does not end the run: the recorder stops writing the log, and
``meta.json`` says ``truncated`` and why (or, if even that cannot be written,
the log does). So that there is room for that and for the summary, the recorder
holds a small reserve file (``.reserve``) while it records and deletes it when
the log stops or closes.
"""

from __future__ import annotations

import contextlib
import json
import logging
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

log = logging.getLogger("cams.record")

LOG = "bus.msgpack"
META = "meta.json"
SUMMARY = "summary.json"
RESERVE = ".reserve"
RESERVE_BYTES = 64 * 1024  # room for meta.json and summary.json once the disk is full


@dataclass(frozen=True)
class Record:
    """One recorded sample."""

    received: float
    key: str
    payload: bytes | None
    alive: bool | None


def unwritable(run_dir: Path) -> str | None:
    """Why a run directory cannot be written (made, a file created there), or None."""
    probe = Path(run_dir) / ".cams-write-check"
    try:
        Path(run_dir).mkdir(parents=True, exist_ok=True)
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        return f"{run_dir}: cannot write the run directory: {exc.strerror or exc}"
    return None


class Recorder:
    """Append-only writer of the bus log of one run."""

    def __init__(self, run_dir: Path, meta: dict[str, Any]):
        self.run_dir = Path(run_dir)
        self.run_dir.mkdir(parents=True, exist_ok=True)
        self.meta = {"schema_version": messages.SCHEMA_VERSION, "started": time.time(), **meta}
        self.records = 0
        self.truncated: str | None = None  # why the log stopped, if it did
        self._reserve = self.run_dir / RESERVE
        with contextlib.suppress(OSError):  # no room even for that: nothing to hold back
            self._reserve.write_bytes(bytes(RESERVE_BYTES))
        self.write_meta()
        self._file: BinaryIO = open(self.run_dir / LOG, "ab")  # noqa: SIM115 (closed in close)
        self._packer = msgpack.Packer(use_bin_type=True)

    def write(self, received: float, key: str, payload: bytes | None, alive: bool | None) -> None:
        """Append one sample (buffered until :meth:`flush`); after a write error, nothing."""
        if self.truncated is None:
            try:
                self._file.write(self._packer.pack([received, key, payload, alive]))
                self.records += 1
            except OSError as exc:
                self._stop(exc)

    def flush(self) -> None:
        """Hand everything written so far to the OS (survives a crash of this process)."""
        if self.truncated is None:
            try:
                self._file.flush()
            except OSError as exc:
                self._stop(exc)

    def _stop(self, exc: OSError) -> None:
        """Stop recording for good after a write error (a full disk) and say so."""
        self.truncated = f"{LOG} stopped after {self.records} records: {exc.strerror or exc}"
        log.error("recording truncated: %s", self.truncated)
        with contextlib.suppress(OSError):
            self._file.close()  # what the OS took is kept; the buffer is lost
        self._release()
        self.write_meta()

    def _release(self) -> None:
        """Give the reserve back to the disk (for meta.json and the summary)."""
        with contextlib.suppress(OSError):
            self._reserve.unlink()

    def write_meta(self, **extra: Any) -> bool:
        """(Re)write meta.json, adding ``extra`` keys (e.g. the result at the end).

        It holds ``truncated`` once the log stopped. Returns False (and says why on
        stderr, as the last place left) when it cannot be written.
        """
        self.meta.update(extra)
        if self.truncated is not None:
            self.meta["truncated"] = self.truncated
        try:
            _write_json(self.run_dir / META, self.meta)
        except OSError as exc:
            note = f"; the recording is truncated: {self.truncated}" if self.truncated else ""
            log.error("cannot write %s: %s%s", self.run_dir / META, exc.strerror or exc, note)
            return False
        return True

    def close(self) -> None:
        """Flush and close the log, and give the reserve back."""
        self.flush()
        if not self._file.closed:
            with contextlib.suppress(OSError):
                self._file.close()
        self._release()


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


def paced(run_dir: Path, speed: float) -> Iterator[tuple[str, bytes]]:
    """(key, payload) of every recorded payload, each when ``speed`` times its pace is due."""
    wall0 = time.monotonic()
    t0 = None
    for record in read_recording(run_dir):
        if record.payload is None:
            continue
        t0 = record.received if t0 is None else t0
        if speed != float("inf"):
            delay = (record.received - t0) / speed - (time.monotonic() - wall0)
            if delay > 0:
                time.sleep(delay)  # pacing to the recorded timeline, not a wait for an event
        yield record.key, record.payload


def republish(run_dir: Path, bus: Bus, speed: float) -> int:
    """Put every recorded payload back on the bus at ``speed`` times its pace; the count."""
    n = 0
    for key, payload in paced(run_dir, speed):
        bus.put_raw(key, payload)
        n += 1
    return n
