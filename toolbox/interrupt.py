"""Prompt, clean stops on SIGINT and SIGTERM.

:func:`install` (the command line calls it) makes both signals set a flag and raise
:class:`toolbox.errors.Interrupted` (a ``KeyboardInterrupt`` carrying the signal
number, so the command exits 130 or 143 and every ``finally`` runs: temporary files are
removed, worker pools terminated).

CasADi catches a ``KeyboardInterrupt`` raised while one of its solvers (IPOPT, CVODES)
runs, prints a warning and returns normally. The flag survives that: long loops over
solves call :func:`check` between solves (or chunks of work) and stop there. Library
code can call :func:`check` freely; without :func:`install` it never raises.

A second signal during that cleanup is ignored (so the cleanup completes); a third ends
the process at once.

Worker processes call :func:`worker_init` so that a terminal's Ctrl-C (sent to the
whole process group) does not print a traceback in every worker; the parent stops them.
They also call :func:`exit_with_parent`, so that a parent killed outright (SIGKILL, which
runs no cleanup) does not leave them running.
"""
from __future__ import annotations

import os
import signal
import threading
from typing import Optional

from toolbox.errors import Interrupted

__all__ = ["install", "check", "requested", "reset", "worker_init", "exit_with_parent",
           "Interrupted"]

_state = {"signum": None, "installed": False, "count": 0}


def _handler(signum, frame):
    # the first signal raises; a second one is ignored so that the cleanup it started
    # (temporary files, worker pools) is not itself interrupted; a third ends the
    # process at once
    _state["signum"] = signum
    _state["count"] += 1
    if _state["count"] == 1:
        raise Interrupted(signum)
    if _state["count"] >= 3:
        os._exit(128 + signum)


def install() -> None:
    """Route SIGINT and SIGTERM to :class:`Interrupted` (main thread only; idempotent)."""
    if threading.current_thread() is not threading.main_thread():
        return
    signal.signal(signal.SIGINT, _handler)
    signal.signal(signal.SIGTERM, _handler)
    _state["installed"] = True


def requested() -> Optional[int]:
    """The signal number of a pending interrupt, or None."""
    return _state["signum"]


def check() -> None:
    """Raise :class:`Interrupted` if a signal arrived (e.g. during a CasADi solve that
    swallowed the ``KeyboardInterrupt``)."""
    if _state["signum"] is not None:
        raise Interrupted(_state["signum"])


def reset() -> None:
    """Forget a pending interrupt (tests, or a caller that handled it)."""
    _state["signum"] = None
    _state["count"] = 0


def worker_init() -> None:
    """Initializer of worker processes: ignore SIGINT (the parent handles it and
    terminates the workers), default SIGTERM, no inherited pending interrupt."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    _state["signum"] = None
    _state["count"] = 0
    _state["installed"] = False


#: PR_SET_PDEATHSIG of prctl(2): a signal the kernel sends when the parent dies (Linux)
_PR_SET_PDEATHSIG = 1


def exit_with_parent(parent_pid: int, poll_s: float = 1.0) -> None:
    """Make this (worker) process end when process ``parent_pid`` ends.

    On Linux the kernel is asked to send SIGKILL to this process when its parent dies
    (``prctl(PR_SET_PDEATHSIG)``, through ctypes); everywhere, a daemon thread also
    checks every ``poll_s`` seconds that the parent is still this process's parent and
    ends the process at once when it is not. A parent that died before this call is
    caught by the first check.
    """
    import ctypes
    import ctypes.util
    import sys
    import time

    if sys.platform.startswith("linux"):
        try:
            libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
            libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0)
        except (OSError, AttributeError):  # pragma: no cover - no libc: the thread remains
            pass
    if os.getppid() != int(parent_pid):
        os._exit(1)

    def watch():
        while True:
            time.sleep(poll_s)
            if os.getppid() != int(parent_pid):
                os._exit(1)

    threading.Thread(target=watch, name="exit-with-parent", daemon=True).start()
