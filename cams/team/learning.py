"""L-ALLIANCE's performance monitors: how long tasks really take against their estimates.

Each completed task gives one sample, the ratio of the claim's actual time to
the estimate made when it began, filed under the robot's model and the task's
behaviour (``"hauler/haul"``). The engine scales estimates by
``mean + 2 * spread`` of those ratios once there are samples, so a model that
is always slower than planned gets more patience, and one that keeps to plan
is not waited on longer than needed. ``cams run --learn FILE`` keeps them in a
JSON file between missions::

    {"version": 1, "ratios": {"hauler/haul": {"n": 3, "mean": 1.12, "spread": 0.04}}}

``spread`` is the sample standard deviation (0 for one sample).
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

VERSION = 1


@dataclass
class Ratio:
    """Running mean and spread of actual / estimated time (Welford's update)."""

    n: int = 0
    mean: float = 0.0
    m2: float = 0.0

    @property
    def spread(self) -> float:
        """Sample standard deviation; 0 below two samples."""
        return math.sqrt(self.m2 / (self.n - 1)) if self.n > 1 else 0.0

    def add(self, ratio: float) -> None:
        """Take in one sample."""
        self.n += 1
        delta = ratio - self.mean
        self.mean += delta / self.n
        self.m2 += delta * (ratio - self.mean)


class Performance:
    """Ratios per ``model/behaviour``; :meth:`factor` is what phi and lambda use."""

    def __init__(self, ratios: dict[str, Ratio] | None = None):
        self.ratios: dict[str, Ratio] = dict(ratios or {})

    def factor(self, kind: str) -> float:
        """``mean + 2 * spread`` of the kind's ratios, or 1 before any sample."""
        r = self.ratios.get(kind)
        return r.mean + 2.0 * r.spread if r is not None and r.n else 1.0

    def add(self, kind: str, actual: float, estimate: float) -> float | None:
        """Record one completed claim; the ratio, or None if the estimate says nothing."""
        if not (estimate > 0.0 and math.isfinite(estimate) and math.isfinite(actual)):
            return None
        ratio = max(actual, 0.0) / estimate
        self.sample(kind, ratio)
        return ratio

    def sample(self, kind: str, ratio: float) -> None:
        """Take in one ratio of actual to estimated time (ignored unless finite, >= 0)."""
        if math.isfinite(ratio) and ratio >= 0.0:
            self.ratios.setdefault(kind, Ratio()).add(ratio)

    def to_json(self) -> dict[str, Any]:
        """The file's content."""
        return {
            "version": VERSION,
            "ratios": {
                k: {"n": r.n, "mean": r.mean, "spread": r.spread}
                for k, r in sorted(self.ratios.items())
            },
        }

    @classmethod
    def load(cls, path: str | Path) -> Performance:
        """Read a learning file; a missing file is no experience yet.

        Raises ValueError ``FILE: key.path: expected ..., found ...`` for a bad one.
        """
        path = Path(path)
        if not path.exists():
            return cls()
        try:
            data = json.loads(path.read_text())
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise ValueError(f"{path}: expected a JSON learning file, found: {exc}") from None
        if not isinstance(data, dict) or data.get("version") != VERSION:
            found = data.get("version") if isinstance(data, dict) else type(data).__name__
            raise ValueError(f"{path}: version: expected {VERSION}, found {found!r}")
        table = data.get("ratios")
        if not isinstance(table, dict):
            raise ValueError(f"{path}: ratios: expected a table, found {table!r}")
        ratios = {}
        for kind, entry in table.items():
            ratios[kind] = _ratio(path, kind, entry)
        return cls(ratios)

    def save(self, path: str | Path) -> None:
        """Write the file atomically (a crash never leaves half a file)."""
        path = Path(path)
        tmp = path.with_name(path.name + ".tmp")
        tmp.write_text(json.dumps(self.to_json(), indent=2) + "\n")
        os.replace(tmp, path)


def _ratio(path: Path, kind: str, entry: Any) -> Ratio:
    where = f"{path}: ratios.{kind}"
    if not isinstance(entry, dict):
        raise ValueError(f"{where}: expected a table with n, mean, spread; found {entry!r}")
    n, mean, spread = entry.get("n"), entry.get("mean"), entry.get("spread")
    if not isinstance(n, int) or isinstance(n, bool) or n < 0:
        raise ValueError(f"{where}.n: expected a count >= 0, found {n!r}")
    for key, value in (("mean", mean), ("spread", spread)):
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ValueError(f"{where}.{key}: expected a number, found {value!r}")
        if not (math.isfinite(value) and value >= 0.0):
            raise ValueError(f"{where}.{key}: expected a finite number >= 0, found {value!r}")
    assert isinstance(mean, int | float) and isinstance(spread, int | float)
    return Ratio(n, float(mean), float(spread) ** 2 * max(n - 1, 0))
