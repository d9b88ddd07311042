"""How well a robot on the field clock keeps its deadlines: a ``loop_timing`` event a window.

On the field clock nothing waits for a slow robot, so its timing is worth
watching: each quantum's lateness (its command sent after the wall time the
quantum was due) and, for a real body, the delay from each odometry sample to
the command that answered it. Every ``WINDOW`` simulated seconds the node
reports both as percentiles in milliseconds (``benchmarks/field_loop.py``
reads them).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

WINDOW = 10.0  # simulated seconds per report
#: Upper edges (ms) of the histogram each report carries, so that windows and robots add up
#: to exact counts (a percentile over a whole run is then known to within a bin).
EDGES_MS = (0.5, 1, 2, 3, 4, 5, 6, 8, 10, 12, 15, 20, 30, 50, 100, 200, 500, 1000, math.inf)


class LoopTiming:
    """Samples of one window, and when the next report is due."""

    def __init__(self) -> None:
        self.late: list[float] = []
        self.answer: list[float] = []
        self.since = 0.0

    def record(self, late: float, answers: list[float]) -> None:
        """One quantum's lateness and the odometry → command delays since the last (wall s)."""
        self.late.append(late)
        self.answer.extend(answers)

    def report(self, t: float) -> dict[str, Any] | None:
        """The window's percentiles once it is over (and a new window), else None."""
        if t < self.since + WINDOW or not self.late:
            return None
        out = {"window": [self.since, t], **_stats("late", self.late)}
        if self.answer:
            out |= _stats("odom_to_cmd", self.answer)
        self.late, self.answer, self.since = [], [], t
        return out


def _stats(name: str, samples: list[float]) -> dict[str, Any]:
    ms = 1e3 * np.asarray(samples)
    p50, p99 = np.percentile(ms, [50, 99])
    counts = np.bincount(np.searchsorted(EDGES_MS, ms), minlength=len(EDGES_MS))
    return {
        f"{name}_n": len(ms),
        f"{name}_p50_ms": round(float(p50), 3),
        f"{name}_p99_ms": round(float(p99), 3),
        f"{name}_max_ms": round(float(ms.max()), 3),
        f"{name}_hist": counts.tolist(),  # samples <= each of EDGES_MS (and > the one before)
    }
