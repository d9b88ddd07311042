"""``cams router``: a zenoh router and nothing else, so that routing outlives mission control.

A mission's processes join every router of ``[bus] routers`` as zenoh clients;
the routers link to each other (each connects to the others), so a robot on
one router hears a robot on another. A router holds no CAMS state: it can be
killed and restarted at any time, and the clients move to another one.
"""

from __future__ import annotations

import contextlib
import logging
import signal
import threading
from typing import Any

import zenoh

from cams.net.bus import BusConfig, BusRefused

log = logging.getLogger("cams.router")


def serve(config: BusConfig) -> None:
    """Route until SIGINT or SIGTERM, then close the session.

    Raises:
        BusRefused: zenoh would not open (an endpoint in use, a bad zenoh file).
    """
    stop = threading.Event()

    def on_signal(signum: int, frame: Any) -> None:
        stop.set()

    old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        try:
            session = zenoh.open(config.to_zenoh())
        except zenoh.ZError as exc:
            raise BusRefused(config, exc) from None
        log.info(
            "routing on %s%s",
            ", ".join(config.listen) or "the zenoh file's endpoints",
            f"; linking to {', '.join(config.connect)}" if config.connect else "",
        )
        try:
            while not stop.wait(0.5):  # not one untimed wait: a signal that one of zenoh's
                pass  # threads takes runs its Python handler only when this thread wakes
            log.info("stopping")
        finally:
            with contextlib.suppress(zenoh.ZError):
                session.close()  # type: ignore[no-untyped-call]  # zenoh ships no stub
    finally:
        for s, handler in old.items():
            signal.signal(s, handler)
