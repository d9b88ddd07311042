"""Typed loading of TOML tables into frozen dataclasses, collecting every problem.

Robot descriptions and mission files share this one mechanism so that both
report errors the same way: ``FILE: key.path: what was expected, what was
found``. Loading never stops at the first problem; it collects them all and
raises one :class:`ValidationError` at the end.

A field's constraints live in its dataclass metadata (see :func:`spec`):
``min``/``max`` bounds (``min_exclusive`` for strictly positive values),
``choices`` for enumerations, ``length`` for fixed-size tuples, ``pattern``
(a regular expression) for names, ``key`` where the TOML key differs from
the Python name (``lambda`` is a keyword), and ``kind`` for what a value means
beyond its type (see :mod:`cams.config.params`: a point on the terrain, a task id).
"""

from __future__ import annotations

import dataclasses
import math
import re
import sys
import tomllib
import types
import typing
from collections.abc import Mapping
from pathlib import Path
from typing import Any, TypedDict, TypeVar

from cams.config import limits

T = TypeVar("T")

_MISSING = dataclasses.MISSING
MAX_INT = 2**63  # integers beyond are no count or seed a file means


class ValidationError(ValueError):
    """One or more problems in an input file; ``problems`` lists them all."""

    def __init__(self, problems: list[str]):
        self.problems = list(problems)
        super().__init__("\n".join(self.problems))


class Problems:
    """Collects ``FILE: key.path: message`` lines for one source file."""

    def __init__(self, source: str | Path):
        self.source = str(source)
        self.lines: list[str] = []
        self.warnings: list[str] = []

    def add(self, path: str, message: str) -> None:
        """Record one problem at a dotted key path (empty for the whole file)."""
        where = f"{self.source}: {path}: " if path else f"{self.source}: "
        self.lines.append(where + message)

    def warn(self, path: str, message: str) -> None:
        """Record something suspicious that does not make the file invalid."""
        self.warnings.append(f"{self.source}: {path}: warning: {message}")

    def raise_if_any(self) -> None:
        """Raise :class:`ValidationError` listing everything recorded."""
        if self.lines:
            raise ValidationError(self.lines)


class Bounds(TypedDict, total=False):
    """Numeric bounds shared by many fields, spread into :func:`spec` (``**POSITIVE``)."""

    min: float
    min_exclusive: bool


POSITIVE: Bounds = {"min": 0.0, "min_exclusive": True}
NON_NEGATIVE: Bounds = {"min": 0.0}


def spec(
    default: Any = _MISSING,
    *,
    min: float | None = None,  # noqa: A002 - reads naturally in field declarations
    max: float | None = None,  # noqa: A002
    min_exclusive: bool = False,
    choices: tuple[str, ...] | None = None,
    length: int | None = None,
    pattern: str | None = None,
    key: str | None = None,
    kind: str | None = None,
    of: tuple[str, ...] | None = None,
    doc: str = "",
    factory: Any = _MISSING,
    compare: bool = True,
) -> Any:
    """Declare a dataclass field with its validation constraints.

    ``compare=False`` keeps a field out of equality and hashing (a table of
    free-form values in a model that caches key on). ``of`` (with
    ``kind=SOURCE``) names the behaviours the source task may have.
    """
    meta = {
        "kind": kind,
        "of": of,
        "min": min,
        "max": max,
        "min_exclusive": min_exclusive,
        "choices": choices,
        "length": length,
        "pattern": pattern,
        "key": key,
        "doc": doc,
    }
    if factory is not _MISSING:
        return dataclasses.field(default_factory=factory, metadata=meta, compare=compare)
    return dataclasses.field(default=default, metadata=meta, compare=compare)


def read_toml(path: Path, problems: Problems) -> dict[str, Any] | None:
    """Read a TOML file, recording a missing file, bad bytes or a syntax error as a problem.

    The file is read whole only up to :data:`cams.config.limits.FILE_BYTES`, and
    tables and arrays nested deeper than :data:`cams.config.limits.DEPTH` are refused.
    """
    try:
        with open(path, "rb") as fh:
            raw = fh.read(int(limits.FILE_BYTES.value) + 1)
    except FileNotFoundError:
        problems.add("", "file not found")
        return None
    except IsADirectoryError:
        problems.add("", "expected a TOML file, found a directory")
        return None
    except OSError as exc:
        problems.add("", f"cannot read the file: {exc.strerror or exc}")
        return None
    if len(raw) > limits.FILE_BYTES.value:
        problems.add("", limits.FILE_BYTES.over(len(raw)))
        return None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        problems.add("", f"expected UTF-8 text, found byte 0x{raw[exc.start]:02x} at {exc.start}")
        return None
    return parse_toml(text, problems)


def parse_toml(text: str, problems: Problems) -> dict[str, Any] | None:
    """TOML text as tables, with :func:`read_toml`'s limits; None after recording why."""
    try:
        table = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        problems.add("", f"not valid TOML: {exc}")
        return None
    except (ValueError, RecursionError) as exc:  # thousands of digits; nesting ~1000 deep
        problems.add("", f"not valid TOML: {type(exc).__name__}: {str(exc)[:200]}")
        return None
    depth = _depth(table)
    if depth > limits.DEPTH.value:
        problems.add("", limits.DEPTH.over(depth))
        return None
    return table


def _depth(value: Any) -> int:
    """How deep arrays and tables nest in ``value`` (iteratively: no recursion limit)."""
    deepest, stack = 0, [(value, 1)]
    while stack:
        item, depth = stack.pop()
        children = item.values() if isinstance(item, dict) else item
        if isinstance(item, dict | list):
            deepest = max(deepest, depth)
            stack.extend((child, depth + 1) for child in children)
    return deepest


def describe(value: Any) -> str:
    """Short human description of a found value, for error messages."""
    name = {
        str: "a string",
        bool: "a boolean",
        int: "an integer",
        float: "a number",
        list: "an array",
        dict: "a table",
    }.get(type(value), type(value).__name__)
    if isinstance(value, int) and not isinstance(value, bool) and abs(value) > 10**40:
        return f"an integer of {len(str(abs(value)))} digits"
    text = repr(value) if not isinstance(value, str) else repr(value[:60])
    if len(text) > 40:
        text = text[:37] + "..."
    return f"{name} {text}" if not isinstance(value, (list, dict)) else name


def load(cls: type[T], table: Any, path: str, problems: Problems) -> T | None:
    """Build dataclass ``cls`` from ``table``; record problems under ``path``.

    Returns None when the table is unusable (the problems say why).
    """
    if not isinstance(table, Mapping):
        problems.add(path, f"expected a table, found {describe(table)}")
        return None
    hints = typing.get_type_hints(cls)
    fields = {
        f.metadata.get("key") or f.name: f
        for f in dataclasses.fields(typing.cast(Any, cls))
        if f.init
    }
    for key in table:
        if key not in fields:
            known = ", ".join(sorted(fields))
            problems.add(_join(path, key), f"unknown key (expected one of: {known})")
    values: dict[str, Any] = {}
    ok = True
    for key, f in fields.items():
        key_path = _join(path, key)
        if key not in table:
            if f.default is _MISSING and f.default_factory is _MISSING:
                problems.add(key_path, f"missing required key ({_type_name(hints[f.name])})")
                ok = False
            continue
        good, value = _convert(hints[f.name], table[key], key_path, problems, f.metadata)
        if good:
            values[f.name] = value
        else:
            ok = False
    if not ok:
        return None
    return cls(**values)


def load_field(cls: type, name: str, value: Any, problems: Problems) -> tuple[bool, Any]:
    """Check and convert the value of one field of dataclass ``cls``; (ok, value)."""
    f = next(f for f in dataclasses.fields(cls) if f.name == name)
    key = f.metadata.get("key") or name
    return _convert(typing.get_type_hints(cls)[name], value, key, problems, f.metadata)


@dataclasses.dataclass(frozen=True)
class FieldInfo:
    """One declared field as a reader sees it: key, type, default, doc, constraints."""

    key: str
    type: str
    default: str | None  # None: required
    doc: str
    constraints: str


def field_table(cls: type) -> list[FieldInfo]:
    """Describe every field of dataclass ``cls``, for listings (``cams behaviors``)."""
    hints = typing.get_type_hints(cls)
    rows = []
    for f in dataclasses.fields(cls):
        if f.default is not _MISSING:
            default: str | None = _toml_text(f.default)
        elif f.default_factory is not _MISSING:
            default = _toml_text(f.default_factory())
        else:
            default = None
        rows.append(
            FieldInfo(
                key=f.metadata.get("key") or f.name,
                type=_type_name(hints[f.name]),
                default=default,
                doc=f.metadata.get("doc", ""),
                constraints=_constraints(f.metadata),
            )
        )
    return rows


def _toml_text(value: Any) -> str:
    if value is None:
        return "none"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (tuple, list)):
        return "[" + ", ".join(_toml_text(v) for v in value) + "]"
    if dataclasses.is_dataclass(value) or isinstance(value, dict):
        return "{}"
    if isinstance(value, str):
        return repr(value)
    return f"{value:g}" if isinstance(value, float) else str(value)


def _constraints(meta: Mapping[str, Any]) -> str:
    parts = []
    if meta.get("min") is not None:
        parts.append(f"{'>' if meta.get('min_exclusive') else '>='} {meta['min']:g}")
    if meta.get("max") is not None:
        parts.append(f"<= {meta['max']:g}")
    if meta.get("length") is not None:
        parts.append(f"{meta['length']} values")
    if meta.get("choices"):
        parts.append("one of " + ", ".join(meta["choices"]))
    if meta.get("pattern"):
        parts.append(f"matching {meta['pattern']}")
    if meta.get("kind"):
        parts.append(f"kind {meta['kind']}")
    return ", ".join(parts)


def _join(path: str, key: str | int) -> str:
    if isinstance(key, int):
        return f"{path}[{key}]"
    return f"{path}.{key}" if path else key


def _type_name(tp: Any) -> str:
    origin = typing.get_origin(tp)
    if tp is float:
        return "a number"
    if tp is int:
        return "an integer"
    if tp is str:
        return "a string"
    if tp is bool:
        return "a boolean"
    if origin in (list, tuple):
        args = [a for a in typing.get_args(tp) if a is not Ellipsis]
        inner = _type_name(args[0]).removeprefix("a ").removeprefix("an ") if args else "value"
        head, _, rest = inner.partition(" of ")
        return f"an array of {head}s" + (f" of {rest}" if rest else "")
    if origin is dict:
        return "a table"
    if origin in (typing.Union, types.UnionType):
        return " or ".join(_type_name(a) for a in typing.get_args(tp) if a is not type(None))
    if dataclasses.is_dataclass(tp):
        return "a table"
    return getattr(tp, "__name__", str(tp))


def _convert(
    tp: Any, value: Any, path: str, problems: Problems, meta: Mapping[str, Any]
) -> tuple[bool, Any]:
    """Check and convert one value; returns (ok, converted)."""
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        options = [a for a in typing.get_args(tp) if a is not type(None)]
        for option in options:
            trial = Problems(problems.source)
            good, converted = _convert(option, value, path, trial, meta)
            if good and not trial.lines:
                return True, converted
        if len(options) == 1:
            return _convert(options[0], value, path, problems, meta)
        problems.add(path, f"expected {_type_name(tp)}, found {describe(value)}")
        return False, None
    if dataclasses.is_dataclass(tp):
        built = load(typing.cast(type, tp), value, path, problems)
        return built is not None, built
    if origin is dict:
        _, inner = typing.get_args(tp)
        if not isinstance(value, Mapping):
            problems.add(path, f"expected a table, found {describe(value)}")
            return False, None
        out = {}
        ok = True
        for key, item in value.items():
            good, converted = _convert(inner, item, _join(path, key), problems, {})
            ok &= good
            out[key] = converted
        return ok, out
    if origin in (list, tuple):
        if not isinstance(value, list):
            problems.add(path, f"expected {_type_name(tp)}, found {describe(value)}")
            return False, None
        if len(value) > limits.LIST.value:
            problems.add(path, limits.LIST.over(len(value)))
            return False, None
        # ``length`` sizes a tuple; on a list it sizes each item (a list of points).
        length = meta.get("length") if origin is tuple else None
        if length is not None and len(value) != length:
            problems.add(path, f"expected {length} values, found {len(value)}")
            return False, None
        args = [a for a in typing.get_args(tp) if a is not Ellipsis]
        inner = args[0] if args else Any
        items = []
        ok = True
        item_meta = {k: v for k, v in meta.items() if k != "length"} if length else meta
        for i, item in enumerate(value):
            good, converted = _convert(inner, item, _join(path, i), problems, item_meta)
            ok &= good
            items.append(converted)
        return ok, (tuple(items) if origin is tuple else items)
    if tp is Any:
        return True, value
    return _scalar(tp, value, path, problems, meta)


def _scalar(
    tp: Any, value: Any, path: str, problems: Problems, meta: Mapping[str, Any]
) -> tuple[bool, Any]:
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            problems.add(path, f"expected a number, found {describe(value)}")
            return False, None
        if isinstance(value, int) and abs(value) > sys.float_info.max:
            problems.add(path, f"expected a finite number, found {describe(value)}")
            return False, None
        value = float(value)
        if not math.isfinite(value):
            problems.add(path, f"expected a finite number, found {value}")
            return False, None
    elif tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            problems.add(path, f"expected an integer, found {describe(value)}")
            return False, None
        if abs(value) > MAX_INT:
            problems.add(path, f"expected an integer within ±2^63, found {describe(value)}")
            return False, None
    elif tp is bool:
        if not isinstance(value, bool):
            problems.add(path, f"expected true or false, found {describe(value)}")
            return False, None
        return True, value
    elif tp is str:
        if not isinstance(value, str):
            problems.add(path, f"expected a string, found {describe(value)}")
            return False, None
        if len(value) > limits.STRING.value:
            problems.add(path, limits.STRING.over(len(value)))
            return False, None
        choices = meta.get("choices")
        if choices and value not in choices:
            problems.add(path, f"expected one of {', '.join(choices)}, found {value!r}")
            return False, None
        pattern = meta.get("pattern")
        if pattern and not re.fullmatch(pattern, value):
            problems.add(path, f"expected a name matching {pattern}, found {value!r}")
            return False, None
        return True, value
    else:  # pragma: no cover - a schema declaration error, not user input
        raise TypeError(f"unsupported field type {tp!r} at {path}")
    low, high = meta.get("min"), meta.get("max")
    if low is not None:
        if meta.get("min_exclusive") and value <= low:
            problems.add(path, f"expected a value > {low:g}, found {value:g}")
            return False, None
        if value < low:
            problems.add(path, f"expected a value >= {low:g}, found {value:g}")
            return False, None
    if high is not None and value > high:
        problems.add(path, f"expected a value <= {high:g}, found {value:g}")
        return False, None
    return True, value
