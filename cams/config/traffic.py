"""``CAMS_TRAFFIC``: how robots treat each other, a switch for tests and benchmarks only.

- ``on`` (the default, also when unset or empty): robots avoid each other, and a
  contact stops both bodies (mission control tells them on ``control/contact``);
- ``off``: the robots' avoidance is switched off; contacts still stop both bodies;
- ``ghost``: bodies pass through each other: mission control still records and
  counts each contact (``collision`` events, the summary) but stops no one, the
  "ghost robots" baseline of a benchmark.

``cams run`` hands its environment to every process it starts, so they all agree.
"""

from __future__ import annotations

import os

ENV = "CAMS_TRAFFIC"
ON, OFF, GHOST = "on", "off", "ghost"
MODES = (ON, OFF, GHOST)


def traffic_mode() -> str:
    """The mode in force: ``on``, ``off`` or ``ghost``.

    Raises:
        ValueError: ``CAMS_TRAFFIC`` holds another value (naming it and the allowed ones).
    """
    text = os.environ.get(ENV, "").strip().lower()
    if not text:
        return ON
    if text not in MODES:
        raise ValueError(
            f"{ENV}={os.environ[ENV]!r}: expected one of {', '.join(MODES)} (or unset: {ON})"
        )
    return text
