"""The processes of ``cams run``, forked from a warm server instead of started cold.

A fresh ``python -m cams.cli robot`` spends about 2 s of CPU before it does
anything: importing numpy, scipy, numba and zenoh, then loading the planner's
compiled kernels. Eight of them starting at once on two cores wait seconds for
each other. The launcher instead has a multiprocessing *forkserver* fork them:
a fresh interpreter of its own that has done all that once (:mod:`cams.runtime.preload`)
and then forks a child per process asked for.

The server never opens a zenoh session and runs no second thread (BLAS is held
to one), so each child starts as a clean copy of a warm process and opens its own
session after the fork. A child is otherwise what a cold start would be: a
process in its own session, its log (appended to) as stdout and stderr, stdin from
``/dev/null``, the launcher's environment, and the command line of the cold
start as its title (what ``ps`` and ``/proc/PID/cmdline`` show).

The server ends when the launcher does, however it ends (its end of a pipe
closes). A child may ask to be signalled then (``orphaned``, the kernel's
parent-death signal), so a launcher killed with SIGKILL leaves nothing running:
mission control takes SIGINT, as on Ctrl-C, and ends the mission.
"""

from __future__ import annotations

import ctypes
import functools
import multiprocessing
import multiprocessing.context
import multiprocessing.forkserver
import os
import runpy
import subprocess
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import setproctitle

#: What the server imports before it forks anything (``cams.cli`` by name, as ``-m`` does).
PRELOAD = ["cams.cli", "cams.runtime.preload"]


@functools.cache
def _server() -> multiprocessing.context.ForkServerContext:
    """The forkserver context (its server starts at the first fork)."""
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # no BLAS thread pool in the server
    context = multiprocessing.get_context("forkserver")
    context.set_forkserver_preload(PRELOAD)
    return context


class Forked:
    """``python -m cams.cli ARGS`` forked by the server; the part of ``Popen`` the launcher uses."""

    def __init__(
        self,
        args: Sequence[str],
        log: Path,
        env: Mapping[str, str],
        orphaned: int | None = None,
    ):
        """``orphaned``: the signal it takes when the server ends (None: none)."""
        self.args = [sys.executable, "-m", "cams.cli", *args]
        self._process = _server().Process(
            target=_child, args=(self.args, str(log), dict(env), orphaned), name=" ".join(args[:1])
        )
        self._process.start()
        self.pid: int = self._process.pid or 0

    @property
    def returncode(self) -> int | None:
        """The exit code, minus the signal that killed it, or None while it runs."""
        return self._process.exitcode

    def poll(self) -> int | None:
        """:attr:`returncode`, without waiting."""
        return self._process.exitcode

    def wait(self, timeout: float | None = None) -> int:
        """The exit code once it has ended; ``subprocess.TimeoutExpired`` after ``timeout``."""
        self._process.join(timeout)
        if (code := self._process.exitcode) is None:
            raise subprocess.TimeoutExpired(self.args, timeout or 0.0)
        return code

    def send_signal(self, sig: int) -> None:
        """Signal it, unless it has ended."""
        if self._process.exitcode is None:
            os.kill(self.pid, sig)


def _child(argv: list[str], log: str, env: dict[str, str], orphaned: int | None) -> None:
    """In the forked child: become the cold start's process, then run the command."""
    _let_the_server_go()
    if orphaned is not None:
        _signal_when_orphaned(orphaned)
    os.setsid()
    setproctitle.setproctitle(" ".join(argv))
    out = os.open(log, os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o644)  # a resumed run's too
    null = os.open(os.devnull, os.O_RDONLY)
    for fd, to in ((out, 1), (out, 2), (null, 0)):
        os.dup2(fd, to)
    os.close(out)
    os.close(null)
    os.environ.clear()
    os.environ.update(env)
    sys.argv = ["cams", *argv[3:]]
    runpy.run_module("cams.cli", run_name="__main__", alter_sys=True)


def _let_the_server_go() -> None:
    """Close the child's copy of the launcher's end of the server's pipe.

    multiprocessing hands every child that end, so the server would live on
    (and no child be orphaned) for as long as any child does. The child forks
    nothing from the server itself.
    """
    server: Any = multiprocessing.forkserver._forkserver  # its fields are private
    if server._forkserver_alive_fd is not None:
        os.close(server._forkserver_alive_fd)
        server._forkserver_alive_fd = None


PR_SET_PDEATHSIG = 1  # prctl(2): the signal this process gets when its parent ends


def _signal_when_orphaned(sig: int) -> None:
    """Take ``sig`` when the server ends; end at once if it already has (Linux)."""
    server = os.getppid()
    libc = ctypes.CDLL(None, use_errno=True)
    if libc.prctl(PR_SET_PDEATHSIG, sig, 0, 0, 0) != 0:
        raise OSError(ctypes.get_errno(), "prctl(PR_SET_PDEATHSIG) failed")
    if os.getppid() != server:  # the launcher was gone before this child began
        os._exit(1)
