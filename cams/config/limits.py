"""Budgets on the work an input file may ask for, checked before anything is allocated.

A mission file is small, but the work it asks for need not be: a 100 000² terrain,
a tick of 1e-300 s or a zip bomb named as the terrain would exhaust memory or
never end. Each budget has a default that fits an ordinary machine and can be
raised per process with an environment variable ``CAMS_LIMIT_<NAME>`` (for
example ``CAMS_LIMIT_CELLS=67108864``); ``cams run`` passes the environment on to
every process it starts, so they all agree.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

ENV_PREFIX = "CAMS_LIMIT_"
COST_BYTES_PER_CELL = 128  # float64 edge costs in 8 directions, and A*'s cell-major copy


@dataclass(frozen=True)
class Limit:
    """One budget: its name (``CAMS_LIMIT_<NAME>``), default and what it counts."""

    name: str
    default: float
    what: str

    @property
    def env(self) -> str:
        """The environment variable that raises it."""
        return ENV_PREFIX + self.name.upper()

    @property
    def value(self) -> float:
        """The budget in force: the environment's value if it is a number, else the default."""
        text = os.environ.get(self.env)
        try:
            return float(text) if text else self.default
        except ValueError:
            return self.default

    def over(self, found: float, unit: str = "") -> str:
        """The message for ``found`` over this budget: the size asked for and how to raise it."""
        return (
            f"expected at most {self.value:g}{unit} {self.what}, found {found:g}{unit} "
            f"(raise the limit with {self.env}=N)"
        )


CELLS = Limit("cells", 4096 * 4096, "terrain samples")
COST_BYTES = Limit("cost_bytes", 4 * 2**30, "bytes of cost arrays per robot model")
TICK_MIN = Limit("tick_min", 0.001, "s")
TICK_MAX = Limit("tick_max", 1.0, "s")
SUBSTEPS = Limit("substeps", 1000, "control sub-steps per tick (tick x control_rate)")
CRATERS = Limit("craters", 10_000, "craters")
BOULDERS = Limit("boulders", 100_000, "boulders")
STRING = Limit("string", 10_000, "characters in a string")
LIST = Limit("list", 100_000, "entries in an array or table")
DEPTH = Limit("depth", 32, "nested arrays and tables")
FILE_BYTES = Limit("file_bytes", 16 * 2**20, "bytes in a mission or robot file")
COORDINATE = Limit("coordinate", 1e9, "from the origin for any coordinate")

ALL = (
    CELLS,
    COST_BYTES,
    TICK_MIN,
    TICK_MAX,
    SUBSTEPS,
    CRATERS,
    BOULDERS,
    STRING,
    LIST,
    DEPTH,
    FILE_BYTES,
    COORDINATE,
)
