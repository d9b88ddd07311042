"""Energy tallied while a behaviour estimates a task: each leg it plans adds its joules.

:meth:`cams.team.behavior.Behavior.energy` opens a tally around the behaviour's
own ``estimate``; every leg that estimate plans (:func:`cams.team.estimate.travel_time`,
or the base class's straight lines) adds the terrain energy of its path, so a
behaviour's energy follows its time estimate without a second model of the task.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator

_open: list[list[float]] = []  # the tallies open now, innermost last (one thread per node)


@contextlib.contextmanager
def tally() -> Iterator[list[float]]:
    """A tally ``[joules]`` that every leg planned inside the ``with`` adds to."""
    box = [0.0]
    _open.append(box)
    try:
        yield box
    finally:
        _open.remove(box)


def add(joules: float) -> None:
    """Add a leg's energy to the innermost open tally, if any."""
    if _open:
        _open[-1][0] += joules
