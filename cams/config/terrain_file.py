"""Terrain files (``.npy``, ``.npz``) read without trusting them.

The header is read first and checked against the budgets (:mod:`cams.config.limits`)
before any data is read; in a ``.npz`` every member's uncompressed size is checked
before it is decompressed, so neither a huge grid nor a zip bomb is ever loaded.
Each problem is one :class:`TerrainFileError` saying what was expected and found.
"""

from __future__ import annotations

import math
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

import numpy as np

from cams.config import limits

NPY_MAGIC = b"\x93NUMPY"
ZIP_MAGIC = b"PK\x03\x04"
SMALL = 4096  # bytes a resolution or origin member may take


class TerrainFileError(ValueError):
    """A terrain file that cannot be used; the message says why."""


@dataclass(frozen=True)
class TerrainFile:
    """A checked terrain file: its elevation grid and what the ``.npz`` says of it."""

    elevation: np.ndarray
    resolution: float | None
    origin: tuple[float, float] | None


def check_file(path: Path) -> None:
    """Raise :class:`TerrainFileError`, in one line, unless ``path`` is a file there is.

    Raises:
        TerrainFileError: missing, a directory (or other non-file), or a name the
            operating system refuses (longer than the file system allows, say).
    """
    try:
        if path.is_file():
            return
        there = path.exists()
    except OSError as exc:
        raise TerrainFileError(f"cannot open {path.name[:60]!r}: {exc.strerror}") from None
    raise TerrainFileError(f"not a file: {path}" if there else f"file not found: {path}")


def read_terrain_file(path: Path) -> TerrainFile:
    """The elevation (and, for ``.npz``, resolution and origin) of a terrain file.

    Raises:
        TerrainFileError: the file is missing, of the wrong kind, over budget,
            truncated, not real numbers, or holds NaN or infinite values.
    """
    path = Path(path)
    if path.suffix not in (".npy", ".npz"):
        raise TerrainFileError(f"expected a .npy or .npz file, found {path.name!r}")
    check_file(path)
    try:
        with open(path, "rb") as fh:
            magic = fh.read(len(NPY_MAGIC))
    except OSError as exc:  # no permission, say
        raise TerrainFileError(f"cannot read {path}: {exc.strerror or exc}") from None
    if path.suffix == ".npy":
        if magic != NPY_MAGIC:
            found = "a zip archive (a .npz named .npy?)" if magic[:4] == ZIP_MAGIC else "no"
            raise TerrainFileError(
                f"not a readable numpy file: expected numpy magic, found {found} header"
            )
        with open(path, "rb") as fh:
            z = _read_npy(fh, "elevation")
        return TerrainFile(z, None, None)
    if magic[:4] != ZIP_MAGIC:
        found = "a .npy file (a .npy named .npz?)" if magic == NPY_MAGIC else "something else"
        raise TerrainFileError(f"expected a .npz (zip) archive, found {found}")
    try:
        with zipfile.ZipFile(path) as zf:
            return _read_npz(zf)
    except (zipfile.BadZipFile, EOFError, OSError, ValueError) as exc:
        if isinstance(exc, TerrainFileError):
            raise
        raise TerrainFileError(f"not a readable .npz archive: {exc}") from None


def _read_npz(zf: zipfile.ZipFile) -> TerrainFile:
    members = {info.filename.removesuffix(".npy"): info for info in zf.infolist()}
    missing = [k for k in ("elevation", "resolution") if k not in members]
    if missing:
        raise TerrainFileError(
            f"missing key(s) {', '.join(missing)}; "
            "expected 'elevation', 'resolution' and optionally 'origin'"
        )
    budget = limits.CELLS.value * 16 + SMALL  # complex128 at most, plus its header
    for name, info in members.items():
        size = budget if name == "elevation" else SMALL
        if info.file_size > size:
            raise TerrainFileError(
                f"{info.filename}: expected at most {size:g} bytes uncompressed, "
                f"found {info.file_size} (raise the limit with {limits.CELLS.env}=N)"
            )

    def member(name: str) -> np.ndarray:
        info = members[name]
        with zf.open(info) as fh:
            return _read_npy(fh, name)

    z = member("elevation")
    res = _scalar(member("resolution"), "resolution")
    if not res > 0:
        raise TerrainFileError(f"resolution: expected metres per cell > 0, found {res:g}")
    origin = None
    if "origin" in members:
        values = member("origin").ravel()
        if values.size != 2:
            raise TerrainFileError(f"origin: expected 2 values (x, y), found {values.size}")
        origin = (_scalar(values[:1], "origin"), _scalar(values[1:], "origin"))
    return TerrainFile(z, res, origin)


def _scalar(a: np.ndarray, what: str) -> float:
    if a.size != 1 or not np.issubdtype(a.dtype, np.number) or np.iscomplexobj(a):
        raise TerrainFileError(f"{what}: expected one real number, found {a.size} of {a.dtype}")
    value = float(a.ravel()[0])
    if not math.isfinite(value):
        raise TerrainFileError(f"{what}: expected a finite number, found {value}")
    return value


def _read_npy(fh: IO[bytes], what: str) -> np.ndarray:
    """One array from an open ``.npy`` stream, its header checked before its data is read."""
    try:
        version = np.lib.format.read_magic(fh)
        header: tuple[Any, bool, np.dtype] = (
            np.lib.format.read_array_header_1_0(fh)
            if version == (1, 0)
            else np.lib.format.read_array_header_2_0(fh)
        )
    except (ValueError, OSError, SyntaxError) as exc:
        raise TerrainFileError(f"{what}: not a readable .npy header: {exc}") from None
    shape, fortran, dtype = header
    if dtype.hasobject or not (np.issubdtype(dtype, np.number) and dtype.kind != "c"):
        raise TerrainFileError(f"{what}: expected real numbers, found dtype {dtype}")
    if what == "elevation":
        if len(shape) != 2 or min(shape) < 2:
            raise TerrainFileError(
                f"elevation: expected a 2-D grid of at least 2 x 2, found shape {shape}"
            )
        cells = shape[0] * shape[1]
        if cells > limits.CELLS.value:
            raise TerrainFileError(
                f"elevation: {limits.CELLS.over(cells)}; shape {shape[0]} x {shape[1]}"
            )
    count = math.prod(shape)
    if count > limits.CELLS.value:
        raise TerrainFileError(f"{what}: {limits.CELLS.over(count)}")
    data = fh.read(count * dtype.itemsize)
    if len(data) != count * dtype.itemsize:
        raise TerrainFileError(
            f"{what}: truncated: expected {count * dtype.itemsize} bytes of data, found {len(data)}"
        )
    a = np.frombuffer(data, dtype=dtype)
    a = a.reshape(shape[::-1]).T if fortran else a.reshape(shape)
    if what == "elevation":
        bad = ~np.isfinite(a)
        if bad.any():
            r, c = np.argwhere(bad)[0]
            raise TerrainFileError(
                f"elevation: {int(bad.sum())} NaN or infinite value(s), first at row {r}, col {c}"
            )
        return a.astype(float)
    return a
